#include "sim/evaluation.h"

#include <fmt/format.h>

#include <algorithm>
#include <atomic>
#include <mutex>
#include <stdexcept>
#include <thread>


namespace awm {

namespace {

// The worker pool of both overloads: scene i comes from scene_at(i).
std::vector<ScenarioResult> evaluate_scenes(const std::function<Scene(size_t)>& scene_at, size_t count,
                                            const std::string& source, const PlannerFactory& make,
                                            const ClosedLoopOptions& options, int threads,
                                            const std::function<void(long)>& progress, std::vector<Scene>* runs,
                                            const WorldPolicyFactory& make_world) {
  std::vector<ScenarioResult> results(count);
  if (runs) runs->assign(count, Scene{});
  std::vector<std::string> errors;
  std::mutex mutex;
  std::atomic<size_t> next{0}, done{0};
  const int workers = std::max(1, threads > 0 ? threads : static_cast<int>(std::thread::hardware_concurrency()));
  // One planner per worker, made here so that a bad name or checkpoint
  // fails before any thread starts.
  std::vector<std::unique_ptr<Planner>> planners;
  std::vector<std::unique_ptr<TokenPolicy>> hosts(workers);
  for (int w = 0; w < workers; ++w) {
    planners.push_back(make());
    if (options.mode == AgentMode::kPolicyHost && !options.world_policy && make_world) hosts[w] = make_world();
  }
  // Scene i as evaluated: the log up to the history end, the simulation after it.
  auto keep_run = [&](size_t i, const Scene& scene, const ClosedLoopRun& run) {
    results[i] = {scene.seed, scene.type, run.metrics};
    if (!runs) return;
    Scene out = scene;
    const int start = scene.history_steps;
    const int steps = static_cast<int>(run.ego.size());
    for (int k = 0; k < steps; ++k) {
      out.agents[0].states[start + k] = run.ego[k];
      out.agents[0].valid[start + k] = 1;
      for (size_t a = 0; a < run.others.size(); ++a) {
        out.agents[a + 1].states[start + k] = run.others[a].states[k];
        out.agents[a + 1].valid[start + k] = run.others[a].valid[k];
      }
    }
    for (Agent& a : out.agents)
      for (int t = start + steps; t < out.num_steps; ++t) a.valid[t] = 0;
    (*runs)[i] = std::move(out);
  };
  // Each worker takes the next `chunk` scenes: one at a time, or in
  // lock-step for planners that batch (a failed batch is re-run scene by
  // scene, so the error names its scene and the others still count).
  const size_t chunk = static_cast<size_t>(std::max(1, planners[0]->batch_size()));
  auto work = [&](int worker) {
    Planner* p = planners[worker].get();
    const bool report = worker == 0;
    ClosedLoopOptions local = options;
    if (hosts[worker]) local.world_policy = hosts[worker].get();
    auto run_one = [&](size_t i) {
      try {
        const Scene scene = scene_at(i);
        keep_run(i, scene, run_closed_loop(scene, *p, local));
      } catch (const std::exception& e) {
        std::lock_guard<std::mutex> lock(mutex);
        errors.push_back(source + " scene #" + std::to_string(i) + ": " + e.what());
      }
    };
    for (size_t first; (first = next.fetch_add(chunk)) < count;) {
      const size_t end = std::min(count, first + chunk);
      if (end - first == 1) {
        run_one(first);
      } else {
        bool batched = false;
        try {
          std::vector<Scene> scenes;
          for (size_t i = first; i < end; ++i) scenes.push_back(scene_at(i));
          std::vector<const Scene*> ptrs;
          for (const Scene& s : scenes) ptrs.push_back(&s);
          const std::vector<ClosedLoopRun> out = run_closed_loop_batch(ptrs, *p, local);
          for (size_t i = first; i < end; ++i) keep_run(i, scenes[i - first], out[i - first]);
          batched = true;
        } catch (const std::exception&) {
        }
        if (!batched)
          for (size_t i = first; i < end; ++i) run_one(i);
      }
      const size_t finished = done.fetch_add(end - first) + (end - first);
      if (report && progress) progress(static_cast<long>(finished));
    }
  };
  std::vector<std::thread> pool;
  for (int w = 1; w < workers; ++w) pool.emplace_back(work, w);
  work(0);
  for (auto& t : pool) t.join();
  if (!errors.empty()) {
    std::sort(errors.begin(), errors.end());
    throw std::runtime_error(std::to_string(errors.size()) + " scenario(s) failed; first: " + errors.front());
  }
  return results;
}

}  // namespace

std::vector<ScenarioResult> evaluate_planner(const DatasetReader& reader, const std::vector<size_t>& indices,
                                             const PlannerFactory& make, const ClosedLoopOptions& options, int threads,
                                             const std::function<void(long)>& progress, std::vector<Scene>* runs,
                                             const WorldPolicyFactory& make_world) {
  return evaluate_scenes([&](size_t i) { return reader.read(indices[i]); }, indices.size(), reader.path(), make,
                         options, threads, progress, runs, make_world);
}

std::vector<size_t> scene_indices(const DatasetReader& reader, size_t count, int per_type) {
  std::vector<size_t> out;
  std::vector<int> taken(kNumScenarioTypes, 0);
  for (size_t i = 0; i < std::min(count, reader.size()); ++i)
    if (per_type <= 0 || taken[static_cast<int>(reader.type(i))]++ < per_type) out.push_back(i);
  return out;
}

std::vector<ScenarioResult> evaluate_planner(const std::vector<const Scene*>& scenes, const PlannerFactory& make,
                                             const ClosedLoopOptions& options, int threads,
                                             const std::function<void(long)>& progress,
                                             const WorldPolicyFactory& make_world, std::vector<Scene>* runs) {
  return evaluate_scenes([&](size_t i) { return *scenes[i]; }, scenes.size(), "scenes", make, options, threads,
                         progress, runs, make_world);
}

std::string failed_comfort_bounds(const ComfortResult& c) {
  std::string out;
  const std::pair<bool, const char*> bounds[] = {{c.lon_accel, "lon_accel"}, {c.lat_accel, "lat_accel"},
                                                 {c.jerk, "jerk"},           {c.lon_jerk, "lon_jerk"},
                                                 {c.yaw_rate, "yaw_rate"},   {c.yaw_accel, "yaw_accel"}};
  for (const auto& [ok, name] : bounds)
    if (!ok) out += (out.empty() ? "" : "|") + std::string(name);
  return out;
}

std::string results_csv(const std::vector<ScenarioResult>& results) {
  std::string out =
      "seed,scenario_type,score,no_at_fault_collisions,drivable_area_compliance,driving_direction_compliance,"
      "making_progress,progress,ttc,speed_limit,comfort,ego_progress_m,expert_progress_m,min_ttc_s,"
      "at_fault_vehicle,at_fault_vru,at_fault_object,comfort_failed\n";
  for (const ScenarioResult& r : results) {
    const ScenarioMetrics& m = r.metrics;
    out += fmt::format("{},{},{:.6f},{},{},{},{},{:.6f},{},{:.6f},{},{:.3f},{:.3f},{:.2f},{},{},{},{}\n", r.seed,
                       scenario_type_name(r.type), m.score, m.no_at_fault_collisions, m.drivable_area_compliance,
                       m.driving_direction_compliance, m.making_progress, m.progress, m.ttc, m.speed_limit, m.comfort,
                       m.ego_progress_m, m.expert_progress_m, std::min(m.min_ttc_s, 99.0), m.at_fault_collisions[0],
                       m.at_fault_collisions[1], m.at_fault_collisions[2], failed_comfort_bounds(m.comfort_bounds));
  }
  return out;
}

std::vector<size_t> select_hardest(const std::vector<ScenarioResult>& results, int per_type) {
  std::vector<std::vector<size_t>> by_type(kNumScenarioTypes);
  for (size_t i = 0; i < results.size(); ++i) by_type[static_cast<int>(results[i].type)].push_back(i);
  std::vector<size_t> picked;
  for (auto& idx : by_type) {
    std::stable_sort(idx.begin(), idx.end(),
                     [&](size_t a, size_t b) { return results[a].metrics.score < results[b].metrics.score; });
    for (size_t k = 0; k < idx.size() && static_cast<int>(k) < per_type; ++k) picked.push_back(idx[k]);
  }
  std::sort(picked.begin(), picked.end());
  return picked;
}

}  // namespace awm
