// A uniform grid over the positions of a scene's agents at one step, so
// that "who is near here" costs the agents of a few cells instead of a scan
// of every agent (reactive traffic at 100 agents).
#pragma once

#include <cstdint>
#include <utility>
#include <vector>

#include "core/geometry.h"
#include "scenario/scene.h"

namespace awm {

class AgentGrid {
 public:
  /// Cells of `cell_size` metres (larger when the agents spread over more
  /// than kMaxCells cells a side).
  explicit AgentGrid(double cell_size = 20.0) : cell_size_(cell_size), cell_(cell_size) {}

  /// Buckets the agents of `world` valid at `step`.
  void build(const Scene& world, int step);

  /// Appends to `out` every agent in a cell that meets the axis-aligned box
  /// [lo, hi]: a superset of the agents inside it, in no particular order.
  void query(const Vec2& lo, const Vec2& hi, std::vector<int>* out) const;

 private:
  static constexpr double kMaxCells = 256.0;
  int64_t cell_of(double x) const;
  double cell_size_, cell_;
  int64_t x0_ = 0, y0_ = 0, nx_ = 0, ny_ = 0;  // cell range covered
  std::vector<int> start_;                      // [nx * ny + 1] CSR offsets into agents_
  std::vector<int> agents_;                     // agent indices, by cell
  std::vector<int> ids_, cells_, fill_;         // scratch of build()
};

}  // namespace awm
