"""Shared by the tests of scripts/*.py: run a script as a user would and
collect failed checks, so that one run reports every failure."""
import os
import subprocess
import sys

ROOT = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))


def script(name):
    """The path of scripts/<name>."""
    return os.path.join(ROOT, "scripts", name)


def run_script(path, *args):
    """Runs the script with this interpreter; stdout and stderr as text."""
    return subprocess.run([sys.executable, path, *args], capture_output=True, text=True)


class Checks:
    def __init__(self, name):
        self.name = name
        self.failures = []

    def __call__(self, cond, what):
        if not cond:
            self.failures.append(what)

    def report(self):
        """Prints every failure and the verdict; the process exit code."""
        for f in self.failures:
            print("FAIL:", f)
        print(f"{self.name}:", "FAILED" if self.failures else "ok")
        return 1 if self.failures else 0
