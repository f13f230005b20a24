// Checkpoints of a TokenModel: the architecture, every parameter by name
// and, for training runs, the optimiser state and the step. Written
// atomically; loading into a model of another architecture fails with a
// message naming each parameter whose shape differs.
#pragma once

#include <stdexcept>
#include <string>
#include <utility>
#include <vector>

#include <torch/optim/optimizer.h>
#include <torch/serialize/input-archive.h>
#include <torch/serialize/output-archive.h>

#include "models/token_model.h"

namespace awm {

class CheckpointError : public std::runtime_error {
 public:
  using std::runtime_error::runtime_error;
};

/// What a checkpoint holds beside the token model (Stage A's bundle: the
/// coalition search's modules, one optimiser per training phase, the
/// resolved config): modules under module/<name>/, optimisers under
/// optimizer/<name>, `text` entries (name, content) under text/<name>.
struct CheckpointExtras {
  std::vector<std::pair<std::string, torch::nn::Module*>> modules;
  std::vector<std::pair<std::string, torch::optim::Optimizer*>> optimizers;
  std::vector<std::pair<std::string, std::string>> text;
};

/// Any torch archive as an awm checkpoint file: the archive's bytes and a
/// footer (magic, length, FNV-1a 64 checksum), written via a temporary file
/// and a rename; an I/O error throws CheckpointError naming the path and
/// leaves the previous file untouched.
void save_archive(const std::string& path, torch::serialize::OutputArchive& archive);
/// Appends the footer save_archive writes after an archive's bytes (magic,
/// length, FNV-1a 64 of `archive_bytes`).
void append_checkpoint_footer(std::string* archive_bytes);
/// The archive of `path` after its footer's checksum and every tensor's
/// storage bounds are verified; throws CheckpointError naming the path (a
/// flipped byte, a truncation or a foreign file never reaches torch's parser).
torch::serialize::InputArchive load_archive(const std::string& path);

/// Writes `path` with save_archive. `optimizer` and `extras` may be null.
void save_checkpoint(const std::string& path, TokenModel& model, torch::optim::Optimizer* optimizer, int64_t step,
                     const CheckpointExtras* extras = nullptr);

/// The architecture stored in a checkpoint.
TokenModelOptions read_checkpoint_options(const std::string& path);

/// Loads the parameters (and the optimiser state when `optimizer` is not
/// null) into `model`; returns the stored step. Throws CheckpointError when
/// the file is missing or unreadable, or when names or shapes differ.
int64_t load_checkpoint(const std::string& path, TokenModel& model, torch::optim::Optimizer* optimizer = nullptr);

/// Loads `extras`' modules (names and shapes checked as for the model),
/// optimisers and text entries (their contents are overwritten) from `path`.
/// Throws CheckpointError naming the first missing entry.
void load_checkpoint_extras(const std::string& path, CheckpointExtras* extras);

/// A model of the checkpoint's architecture with its parameters (the
/// step and any optimiser state ignored).
TokenModel load_token_model(const std::string& path);

/// A deep copy of `model`: the same architecture with its parameters and
/// buffers copied (a snapshot that later training does not touch).
TokenModel clone_model(const TokenModel& model);

/// Copies `from`'s parameters and buffers into `to`, by name (the same
/// architecture): refreshes a snapshot.
void copy_model_state(const TokenModel& from, TokenModel& to);

}  // namespace awm
