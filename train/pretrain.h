// Next-token pretraining (paper Eq. 1, App. B.1; DESIGN.md 4.5) of the
// benign world model pi_pred (every agent) and the nominal planner (the
// ego), both TokenModel instances: teacher-forced cross-entropy with label
// smoothing over all valid agent steps in one causal pass, AdamW with
// warm-up and cosine decay, gradient clipping, validation every N steps,
// atomic checkpoints and exact resume. No torch in this header.
#pragma once

#include <cstdint>
#include <string>
#include <vector>

#include "models/model_config.h"
#include "scenario/scene.h"
#include "sim/open_loop.h"

namespace awm {

class RunDirectory;
struct TokenVocabulary;

struct PretrainConfig {
  std::string target = "world";  ///< "world" (all agents) or "planner" (the ego)
  std::string init;              ///< planner only: world-model checkpoint to start from; empty = scratch (the CLI resolves its default)
  int steps = 2000;
  int batch_scenes = 8;
  double lr = 1e-3;
  double weight_decay = 1e-4;  ///< Plan-R1's, on linear weights only (train/optimizer.h)
  int warmup_steps = 100;
  double min_lr_ratio = 0.05;
  double clip_norm = 1.0;
  double label_smoothing = 0.1;
  int val_every = 200;
  int val_scenes = 32;
  int open_loop_scenes = 16;
  int open_loop_top_k = 5;
  int checkpoint_every = 200;
  int threads = 0;
  uint64_t seed = 1;
  bool map_along_ego_path = false;
  int token_noise_top_k = 0;
  double ego_state_dropout = 0.0;  ///< planner: share of training scenes whose ego inputs lose tokens and speed
  double departure_weight = 1.0;   ///< loss weight of the steps whose target departs from the current motion
  double departure_accel = 1.5;    ///< m/s^2: the speed change between two tokens that counts as a departure
  std::string nonfinite = "stop";  ///< a non-finite loss or gradient: "stop" the run or "skip" the step

  template <class V>
  void visit(V& v) {
    v.choice("target", target, {"world", "planner"}, "world = pi_pred on all agents, planner = the ego only");
    v("init", init,
      "planner: checkpoint of a world model to start from (empty: the experiment's world/checkpoint.pt; none: from scratch)");
    v("steps", steps, "optimiser steps");
    v("batch_scenes", batch_scenes, "scenes per batch");
    v("lr", lr, "peak learning rate (AdamW)");
    v("weight_decay", weight_decay, "AdamW weight decay on the linear layers' weights (biases, norms and embeddings get none), Plan-R1's 1e-4");
    v("warmup_steps", warmup_steps, "linear warm-up steps before the cosine decay");
    v("min_lr_ratio", min_lr_ratio, "final learning rate / peak");
    v("clip_norm", clip_norm, "gradient norm clip");
    v("label_smoothing", label_smoothing, "cross-entropy label smoothing");
    v("val_every", val_every, "steps between validations (and at the end)");
    v("val_scenes", val_scenes, "val14 scenes used for validation");
    v("open_loop_scenes", open_loop_scenes, "world model: val14 scenes of the final open-loop rollouts (6 samples each)");
    v("open_loop_top_k", open_loop_top_k,
      "world model: the open-loop rollouts again, sampling the k most likely tokens (0: only the whole vocabulary)");
    v("checkpoint_every", checkpoint_every, "steps between checkpoints (and at the end)");
    v("threads", threads, "torch intra-op threads; 0 = one per core");
    v("seed", seed, "seed of the initialisation and of the batch order");
    v.choice("nonfinite", nonfinite, {"stop", "skip"},
             "a step whose loss or gradient is not finite: stop = end the run with an error naming the step (the last "
             "checkpoint stays the last good one), skip = drop that update and report how many were dropped");
    v("map_along_ego_path", map_along_ego_path,
      "training batches hold the polygons nearest to the ego's whole logged path, not to its position at the history end");
    v("token_noise_top_k", token_noise_top_k,
      "training batches draw each token uniformly from the k nearest to the log, from the pose the drawn ones reached (SMART's rollout-aware targets: states off the log with targets back to it); <= 1 = the nearest token");
    v("ego_state_dropout", ego_state_dropout,
      "planner: share of training scenes whose ego is fed no motion tokens and zero speed (PlanTF-style state dropout against copying its own past); 0 = off");
    v("departure_weight", departure_weight,
      "cross-entropy weight of the steps whose target token changes speed by more than departure_accel against the token "
      "before it (braking onsets, starts): the steps the scene decides, not the agent's own past; 1 = every step alike");
    v("departure_accel", departure_accel, "m/s^2: the speed change between consecutive tokens that makes a step a departure");
  }
};

struct ModelInputs;

/// PlanTF-style state dropout: in each scene b of the batch, with
/// probability p (a pure function of seed, step and b), the ego slot's
/// motion-token inputs become "no token" and its speed 0 at every step; its
/// poses, and so its temporal attention, stay. Targets are untouched.
void drop_ego_state(ModelInputs* inputs, double p, uint64_t seed, int step);

/// Throws std::invalid_argument naming the first key of `config` or `model`
/// with a value out of range.
void validate(const PretrainConfig& config, const ModelConfig& model);

/// Validation figures of one model.
struct PretrainValidation {
  double loss = 0.0;
  double top1[3] = {0, 0, 0}, top5[3] = {0, 0, 0};  ///< per token type (vehicle, pedestrian, cyclist)
  int64_t counted[3] = {0, 0, 0};                   ///< scored steps per type
};

struct PretrainResult {
  int steps_done = 0;
  double final_loss = 0.0;
  int skipped_steps = 0;  ///< updates dropped under pretrain.nonfinite = skip
  PretrainValidation validation;
  /// World model only: open-loop 8 s rollouts on val14 (6 samples; whole
  /// vocabulary and top-k) next to constant velocity and the log (models
  /// empty when not run).
  OpenLoopTable open_loop;
  double seconds = 0.0;
  std::string checkpoint;
};

/// Expert-relabelled scenes mixed into the planner's training batches (awm
/// dagger, train/dagger.h): the ego of such a scene is scored only from its
/// history end on, where the expert drives; before it, the planner did.
struct RelabelledMix {
  const std::vector<Scene>* scenes = nullptr;
  double share = 0.0;  ///< of each batch's scenes (at least one when > 0 and there are scenes)
};

/// Trains on `train` (and `relabelled`), validates on `val`, checkpoints to
/// <run>/checkpoint.pt. With `resume`, continues from that checkpoint
/// (same config and seed: the same parameters as an uninterrupted run).
PretrainResult run_pretraining(const PretrainConfig& config, const ModelConfig& model, const TokenVocabulary& vocab,
                               const std::vector<Scene>& train, const std::vector<Scene>& val, const RunDirectory& run,
                               bool resume, const RelabelledMix& relabelled = {});

}  // namespace awm
