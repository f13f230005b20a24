#!/usr/bin/env python3
"""Checks an exported AWM token model from Python.

    check_torchscript.py POLICY.pt PARITY.pt

PARITY.pt is a TorchScript module whose attributes hold example inputs
(the ModelInputs names of docs/models.md) and the logits the native C++
model gave for them. Prints the largest absolute difference and exits 1
if it is above 1e-5. Needs Debian's python3-torch (/usr/bin/python3).
"""
import sys


def main():
    if len(sys.argv) != 3:
        sys.exit(__doc__)
    try:
        import torch
    except ImportError as e:
        sys.exit(f"{e}: needs Debian's python3-torch (run with /usr/bin/python3)")
    policy = torch.jit.load(sys.argv[1])
    parity = torch.jit.load(sys.argv[2])
    names = ["agent_pose", "agent_speed", "agent_size", "agent_type", "agent_token", "agent_valid", "agent_signal",
             "agent_signal_distance", "agent_lane", "role",
             "map_points", "map_pose", "map_type", "map_speed", "map_route", "map_valid"]
    inputs = [getattr(parity, n) for n in names]
    with torch.no_grad():
        logits = policy(*inputs)
    expected = parity.logits
    if logits.shape != expected.shape:
        sys.exit(f"shape {tuple(logits.shape)} != expected {tuple(expected.shape)}")
    diff = (logits - expected).abs().max().item()
    print(f"logits {tuple(logits.shape)}, max |python - native| = {diff:.3g}")
    sys.exit(0 if diff <= 1e-5 else 1)


if __name__ == "__main__":
    main()
