#include "models/model_config.h"

#include "core/config_checks.h"
#include "models/token_model.h"

namespace awm {

void validate(const ModelConfig& m) {
  const SectionChecks check("model");
  using L = ModelLimits;
  check.in_range("hidden", m.hidden, 1, L::kMaxHidden);
  check.in_range("heads", m.heads, 1, L::kMaxHeads);
  if (m.hidden % m.heads != 0)
    throw std::invalid_argument(fmt::format("model.hidden ({}) must be a multiple of model.heads ({})", m.hidden, m.heads));
  check.in_range("blocks", m.blocks, 1, L::kMaxBlocks);
  check.in_range("max_agents", m.max_agents, 1, 4096);
  check.in_range("max_polygons", m.max_polygons, 1, 100000);
  check.in_range("map_neighbours", m.map_neighbours, 1, L::kMaxNeighbours);
  check.in_range("agent_neighbours", m.agent_neighbours, 1, L::kMaxNeighbours);
  check.in_range("temporal_window", m.temporal_window, 1, L::kMaxTemporalWindow);
  check.in_range("map_radius", m.map_radius, 1e-3, L::kMaxRadius);
  check.in_range("agent_radius", m.agent_radius, 1e-3, L::kMaxRadius);
  check.in_range("map_route_ahead", m.map_route_ahead, 0.0, L::kMaxRouteAhead);
}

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
  o.lead_input = m.lead_input;
  o.lane_input = m.lane_input;
  o.map_route_ahead = m.map_route_ahead;
  return o;
}

}  // namespace awm
