#include "sim/agent_grid.h"

#include <algorithm>
#include <cmath>

namespace awm {

int64_t AgentGrid::cell_of(double x) const { return static_cast<int64_t>(std::floor(x / cell_)); }

void AgentGrid::build(const Scene& world, int step) {
  agents_.clear();
  ids_.clear();
  double xmin = 0, xmax = 0, ymin = 0, ymax = 0;
  for (size_t j = 0; j < world.agents.size(); ++j) {
    const Agent& a = world.agents[j];
    if (!a.valid[step]) continue;
    const double x = a.states[step].x, y = a.states[step].y;
    if (ids_.empty()) xmin = xmax = x, ymin = ymax = y;
    xmin = std::min(xmin, x), xmax = std::max(xmax, x), ymin = std::min(ymin, y), ymax = std::max(ymax, y);
    ids_.push_back(static_cast<int>(j));
  }
  // At most kMaxCells cells a side, however far apart the agents are.
  cell_ = std::max({cell_size_, (xmax - xmin) / kMaxCells, (ymax - ymin) / kMaxCells});
  x0_ = cell_of(xmin), y0_ = cell_of(ymin);
  nx_ = ids_.empty() ? 0 : cell_of(xmax) - x0_ + 1;
  ny_ = ids_.empty() ? 0 : cell_of(ymax) - y0_ + 1;
  start_.assign(size_t(nx_ * ny_ + 1), 0);
  cells_.resize(ids_.size());
  for (size_t k = 0; k < ids_.size(); ++k) {
    const AgentState& s = world.agents[size_t(ids_[k])].states[step];
    cells_[k] = static_cast<int>((cell_of(s.y) - y0_) * nx_ + (cell_of(s.x) - x0_));
    ++start_[size_t(cells_[k]) + 1];
  }
  for (size_t c = 1; c < start_.size(); ++c) start_[c] += start_[c - 1];
  agents_.resize(ids_.size());
  fill_.assign(start_.begin(), start_.end() - 1);
  for (size_t k = 0; k < ids_.size(); ++k) agents_[size_t(fill_[size_t(cells_[k])]++)] = ids_[k];
}

void AgentGrid::query(const Vec2& lo, const Vec2& hi, std::vector<int>* out) const {
  if (nx_ == 0) return;
  const int64_t cx0 = std::max(cell_of(lo.x), x0_), cx1 = std::min(cell_of(hi.x), x0_ + nx_ - 1);
  const int64_t cy0 = std::max(cell_of(lo.y), y0_), cy1 = std::min(cell_of(hi.y), y0_ + ny_ - 1);
  for (int64_t cy = cy0; cy <= cy1; ++cy)
    for (int64_t cx = cx0; cx <= cx1; ++cx) {
      const size_t c = size_t((cy - y0_) * nx_ + (cx - x0_));
      out->insert(out->end(), agents_.begin() + start_[c], agents_.begin() + start_[c + 1]);
    }
}

}  // namespace awm
