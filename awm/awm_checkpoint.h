// The AWM bundle Stage A writes and Stage B, `awm probe` and `awm export`
// read: the role-conditioned host pi_awm (a token-model checkpoint) with the
// coalition search's selector, pair ranker and calibrator, their width and
// the resolved config of the run that trained them.
#pragma once

#include <memory>
#include <string>

#include "awm/coalition_search.h"
#include "models/checkpoint.h"

namespace awm {

struct AwmBundle {
  TokenModel host{nullptr};
  std::unique_ptr<CoalitionSearch> search;
  int search_hidden = 0;
  std::string config_yaml;  ///< the resolved config of the Stage A run
};

/// The checkpoint entries of `search` (its three modules), for save_checkpoint.
CheckpointExtras search_extras(CoalitionSearch& search);

/// Writes the bundle to `path` (atomically).
void save_awm_bundle(const std::string& path, TokenModel& host, CoalitionSearch& search, int search_hidden,
                     const std::string& config_yaml, int64_t step);

/// Whether `path` holds a coalition search (a Stage A bundle) rather than a
/// bare token model.
bool is_awm_bundle(const std::string& path);

/// Reads a bundle; CheckpointError naming `path` when it is not one.
AwmBundle load_awm_bundle(const std::string& path);

}  // namespace awm
