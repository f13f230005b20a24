// Does a scene show what its scenario type promises? Label checks on the
// expert log after the closed-loop start, in the spirit of nuPlan's scenario
// tagging (e.g. a starting_left_turn ego really turns left). The generator
// re-draws scenes that fail them.
#pragma once

#include <string>

#include "scenario/scene.h"

namespace awm {

/// True when `scene` exhibits its scenario type; otherwise false with the
/// reason in `why` (if given). Long-tail templates are accepted by
/// construction except for their defining actor (a pedestrian, a parked
/// vehicle, cones, a slow lead).
bool matches_scenario_type(const Scene& scene, std::string* why = nullptr);

}  // namespace awm
