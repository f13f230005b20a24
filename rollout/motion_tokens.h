// Motion tokens (DESIGN.md 4.2, paper Sec. 2.1 / App. B.1; SMART and
// Plan-R1 style): per agent type, a vocabulary of 0.5 s motion primitives,
// each the 5 poses at 0.1 .. 0.5 s relative to the pose at the token start.
// Built by k-disks clustering on box-corner displacements; logs are
// tokenized by the nearest token in average corner distance, composed onto
// the *reconstructed* pose so that error does not drift.
#pragma once

#include <array>
#include <cstdint>
#include <functional>
#include <stdexcept>
#include <string>
#include <vector>

#include "core/geometry.h"
#include "core/random.h"
#include "scenario/dataset.h"
#include "scenario/scene.h"

namespace awm {

constexpr int kStepsPerToken = 5;
constexpr double kTokenSeconds = 0.5;  ///< the span of one token (kStepsPerToken log steps of 0.1 s)
/// The most tokens a type's vocabulary may hold (vocabulary files, checkpoints).
constexpr int kMaxTokensPerType = 65536;
/// Agent types that move and so have a vocabulary: vehicle, pedestrian, cyclist.
constexpr int kNumTokenTypes = 3;
/// Index into the per-type tables, or -1 for types without tokens (static).
inline int token_type_index(AgentType t) { return t == AgentType::kStatic ? -1 : static_cast<int>(t); }
/// "vehicle", "pedestrian", "cyclist" for token type indices 0, 1, 2.
inline const char* token_type_name(int type) { return agent_type_name(static_cast<AgentType>(type)); }

/// One primitive: relative (x, y, heading) after each of its 5 sub-steps.
struct MotionToken {
  std::array<Pose2, kStepsPerToken> poses;
  const Pose2& end() const { return poses.back(); }
};

/// A token moving `length` metres straight ahead in 0.5 s at constant speed.
MotionToken straight_token(double length);

class TokenError : public std::runtime_error {
 public:
  using std::runtime_error::runtime_error;
};

struct TokenVocabulary {
  /// tokens[type][k], type as token_type_index.
  std::array<std::vector<MotionToken>, kNumTokenTypes> tokens;
  /// Reference box (length, width) per type for the corner distance.
  std::array<std::array<double, 2>, kNumTokenTypes> box = {{{4.8, 2.0}, {1.0, 1.0}, {2.0, 1.0}}};

  int size(int type) const { return static_cast<int>(tokens[type].size()); }
  /// Index of the token whose end box, composed onto `from`, is nearest to
  /// `target` in average corner distance; writes that distance if asked.
  /// Call finalize() after changing `tokens` or `box`.
  int nearest(int type, const Pose2& from, const Pose2& target, double* distance = nullptr) const;
  /// The `k` tokens nearest in that distance, nearest first (ties by index).
  std::vector<int> nearest_k(int type, const Pose2& from, const Pose2& target, int k) const;
  /// Caches the end-box corners of every token (done by build / load).
  void finalize();

 private:
  std::array<std::vector<std::array<Vec2, 4>>, kNumTokenTypes> end_corners_;
};

/// Average distance between corresponding corners of two boxes of the same
/// size (the tokenizer's and k-disks' metric).
double corner_distance(const Pose2& a, const Pose2& b, double length, double width);

struct KDisksOptions {
  int vocab_size = 1024;
  int max_samples = 200000;   ///< candidate segments kept per type (reservoir)
  uint64_t seed = 1;
};

/// `awm tokenize`: the vocabulary built from one split, evaluated on another.
struct TokenizerConfig {
  int vocab_size = 1024;
  int max_samples = 200000;
  uint64_t seed = 1;
  std::string train_file;  ///< empty: <generate.output_dir>/train.h5
  std::string eval_file;   ///< empty: <generate.output_dir>/val14.h5
  std::string output;      ///< empty: <generate.output_dir>/tokens.h5

  KDisksOptions kdisks() const { return {vocab_size, max_samples, seed}; }
  /// Throws std::invalid_argument naming the first key out of range.
  void validate() const;
  template <class V>
  void visit(V& v) {
    v("vocab_size", vocab_size, "tokens per agent type (1024 as Plan-R1 / SMART)");
    v("max_samples", max_samples, "logged 0.5 s segments sampled per type for k-disks");
    v("seed", seed, "seed of the sampling and of k-disks");
    v("train_file", train_file, "scenes the vocabulary is built from; empty: <generate.output_dir>/train.h5");
    v("eval_file", eval_file, "scenes the reconstruction error is measured on; empty: <generate.output_dir>/val14.h5");
    v("output", output, "vocabulary file; empty: <generate.output_dir>/tokens.h5");
  }
};

/// Throws TokenError("where: ...") unless the vehicle table holds at least 2
/// tokens, every table at most 65536 distinct finite tokens within physical
/// reach (120 m/s), and every reference box is a positive size.
/// save_vocabulary and load_vocabulary apply it.
void validate_vocabulary(const TokenVocabulary& vocab, const std::string& where);

/// Candidate 0.5 s segments of the valid logged motion of every agent, in
/// the start pose's frame, per type (aligned to steps 0, 5, 10, ...): a
/// uniform reservoir of at most max_samples per type, fed scene by scene.
class SegmentSampler {
 public:
  explicit SegmentSampler(const KDisksOptions& options);
  void add(const Scene& scene);
  const std::array<std::vector<MotionToken>, kNumTokenTypes>& segments() const { return segments_; }
  /// Segments seen per type (before sampling).
  const std::array<long, kNumTokenTypes>& seen() const { return seen_; }

 private:
  KDisksOptions options_;
  Rng rng_;
  std::array<std::vector<MotionToken>, kNumTokenTypes> segments_;
  std::array<long, kNumTokenTypes> seen_ = {};
};

/// k-disks: repeatedly pick a random remaining candidate as a token and
/// drop every candidate within `delta` of it (average end-corner distance);
/// `delta` shrinks until the vocabulary reaches vocab_size (or candidates
/// run out). Deterministic by options.seed.
TokenVocabulary build_vocabulary(const std::array<std::vector<MotionToken>, kNumTokenTypes>& segments,
                                 const KDisksOptions& options);
/// The same from every segment a SegmentSampler draws from `scenes`.
TokenVocabulary build_vocabulary(const std::vector<Scene>& scenes, const KDisksOptions& options);

/// Feeds `sampler` every scene of `reader`, read in blocks of 256;
/// `progress(done)` after each block.
void sample_segments(const DatasetReader& reader, SegmentSampler* sampler,
                     const std::function<void(long done)>& progress = {});

/// One agent's log as tokens.
struct TokenizedAgent {
  /// [num_steps / 5] token per interval, -1 where the agent is not valid at
  /// both its ends.
  std::vector<int32_t> tokens;
  /// [num_steps / 5] the training target of each interval: the token nearest
  /// to the log from the reconstructed pose (equal to `tokens` without
  /// TokenNoise; with it, the token that steers back to the log).
  std::vector<int32_t> targets;
  /// [num_steps] reconstructed poses (invalid where the log is invalid).
  std::vector<Pose2> reconstructed;
  /// Average corner distance between the reconstructed and logged box at
  /// each token end, [num_steps / 5] (0 where no token).
  std::vector<double> end_error;
};

/// Training-time tokenisation noise (after SMART's rollout-aware tokens):
/// each token is drawn uniformly from the top_k nearest to the logged pose
/// 0.5 s ahead, matched from the pose the drawn tokens so far reached, so
/// the sequence wanders off the log. The target of each interval stays the
/// nearest token from there (TokenizedAgent::targets), the one that steers
/// back: the model sees states off the log, with targets that return to it
/// (DAgger's correction), and is never taught the noise itself.
/// top_k <= 1: the nearest token, no noise.
struct TokenNoise {
  int top_k = 0;
  uint64_t seed = 0;  ///< the draws of token t use derive_seed(seed, t)
};

/// Tokenizes `agent` from `first_step` (a multiple of 5) on, starting from
/// the logged pose there and restarting from the logged pose after a gap in
/// validity. Agents of types without tokens give an empty result. With
/// `end_step` >= 0 only the intervals that end at or before it are
/// tokenized (a rollout's history: the tokens are causal, so those are the
/// tokens of the whole log); the later ones stay -1.
TokenizedAgent tokenize_agent(const TokenVocabulary& vocab, const Agent& agent, int first_step = 0,
                              const TokenNoise& noise = {}, int end_step = -1);

/// Reconstruction quality of a vocabulary on some scenes, per type.
struct ReconstructionError {
  std::array<double, kNumTokenTypes> corner = {};  ///< mean end-corner distance, m
  std::array<double, kNumTokenTypes> ade = {};     ///< over `horizon_steps` after the current step
  std::array<double, kNumTokenTypes> fde = {};
  std::array<long, kNumTokenTypes> tokens = {};    ///< tokenized intervals
  std::array<long, kNumTokenTypes> agents = {};    ///< agents with a full horizon
};

ReconstructionError reconstruction_error(const TokenVocabulary& vocab, const std::vector<Scene>& scenes,
                                         int horizon_steps = 80);

/// HDF5 (format "awm-tokens", version 1): /vehicle, /pedestrian, /cyclist
/// as float32 [K, 5, 3] (x, y, heading), box sizes as attributes. Atomic.
void save_vocabulary(const std::string& path, const TokenVocabulary& vocab);
/// Throws TokenError naming the file for missing, malformed or foreign files.
TokenVocabulary load_vocabulary(const std::string& path);

}  // namespace awm
