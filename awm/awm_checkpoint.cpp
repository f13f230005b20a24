#include "awm/awm_checkpoint.h"

namespace awm {

CheckpointExtras search_extras(CoalitionSearch& search) {
  CheckpointExtras e;
  e.modules = {{"selector", search.selector.ptr().get()},
               {"ranker", search.ranker.ptr().get()},
               {"calibrator", search.calibrator.ptr().get()}};
  return e;
}

void save_awm_bundle(const std::string& path, TokenModel& host, CoalitionSearch& search, int search_hidden,
                     const std::string& config_yaml, int64_t step) {
  CheckpointExtras e = search_extras(search);
  e.text = {{"search_hidden", std::to_string(search_hidden)}, {"config", config_yaml}};
  save_checkpoint(path, host, nullptr, step, &e);
}

bool is_awm_bundle(const std::string& path) {
  CheckpointExtras e;
  e.text = {{"search_hidden", ""}};
  try {
    load_checkpoint_extras(path, &e);
  } catch (const CheckpointError&) {
    return false;
  }
  return true;
}

AwmBundle load_awm_bundle(const std::string& path) {
  CheckpointExtras meta;
  meta.text = {{"search_hidden", ""}, {"config", ""}};
  try {
    load_checkpoint_extras(path, &meta);
  } catch (const CheckpointError& e) {
    throw CheckpointError(std::string(e.what()) + ": not an AWM bundle (awm stage-a writes one, stage-a/awm.pt)");
  }
  AwmBundle b;
  try {
    b.search_hidden = std::stoi(meta.text[0].second);
  } catch (const std::exception&) {
    throw CheckpointError("checkpoint '" + path + "' has an unreadable 'text/search_hidden': '" + meta.text[0].second + "'");
  }
  if (b.search_hidden < 1 || b.search_hidden > 65536)
    throw CheckpointError("checkpoint '" + path + "': search_hidden " + std::to_string(b.search_hidden) + " is out of range");
  b.config_yaml = meta.text[1].second;
  b.host = load_token_model(path);
  b.search = std::make_unique<CoalitionSearch>(b.host->options().hidden, b.search_hidden);
  CheckpointExtras modules = search_extras(*b.search);
  load_checkpoint_extras(path, &modules);
  return b;
}

}  // namespace awm
