#include "models/model_config.h"

#include "models/token_model.h"

namespace awm {

TokenModelOptions token_model_options(const ModelConfig& m, int vocab_size) {
  TokenModelOptions o;
  o.hidden = m.hidden;
  o.heads = m.heads;
  o.blocks = m.blocks;
  o.vocab_size = vocab_size;
  o.map_neighbours = m.map_neighbours;
  o.agent_neighbours = m.agent_neighbours;
  o.temporal_window = m.temporal_window;
  o.map_radius = m.map_radius;
  o.agent_radius = m.agent_radius;
  o.ego_history = m.ego_history;
  o.ego_tokens = m.ego_tokens;
  return o;
}

}  // namespace awm
