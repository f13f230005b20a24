#include <algorithm>
#include <array>
#include <cmath>
#include <map>

#include <gtest/gtest.h>

#include <torch/nn/functional/loss.h>
#include <torch/optim/adamw.h>

#include "models/learned_policy.h"
#include "models/model_inputs.h"
#include "models/token_model.h"
#include "scenario/scenario_generator.h"
#include "tests/model_test_support.h"
#include "rollout/token_rollout.h"

namespace awm {
namespace {

TokenModelOptions tiny_options() { return testing::small_options(32, 4, 2, 64); }

// The model of seed 0 with options `o` in eval mode (call under a NoGradGuard).
TokenModel eval_model(const TokenModelOptions& o = tiny_options()) {
  torch::manual_seed(0);
  TokenModel model(o);
  model->eval();
  return model;
}

const testing::TokenFixture& fixture() {
  static const testing::TokenFixture f = testing::token_fixture(3, 5, 64, 64);
  return f;
}

ModelInputs clone(const ModelInputs& in) {
  ModelInputs o = in;
  for (torch::Tensor* t : {&o.agent_pose, &o.agent_speed, &o.agent_size, &o.agent_type, &o.agent_token, &o.agent_valid,
                           &o.agent_signal, &o.agent_signal_distance, &o.agent_lane, &o.role, &o.map_points, &o.map_pose, &o.map_type, &o.map_speed, &o.map_route, &o.map_valid})
    *t = t->clone();
  return o;
}

TEST(RelativeAttention, EqualsTheNaivePairwiseFormula) {
  // k_ij = W_k h_j + b_k + U_k e_ij, v_ij likewise, softmax over the
  // attended keys, rows without keys give the output bias: written out pair
  // by pair against the factorised module.
  torch::manual_seed(3);
  const int64_t G = 2, Q = 3, K = 5, Kn = 3, H = 8, heads = 2, d = H / heads;
  RelativeAttention attention(H, heads);
  const torch::Tensor query = torch::randn({G, Q, H}), key = torch::randn({G, K, H});
  const torch::Tensor index = torch::tensor({4, 0, 2, 1, 3, 0, 2, 2, 2, 0, 1, 2, 3, 4, 0, 1, 0, 4}).view({G, Q, Kn});
  const torch::Tensor embedding = torch::randn({G, Q, Kn, H});
  torch::Tensor mask = torch::ones({G, Q, Kn}, torch::kBool);
  mask[0][1][2] = false;
  mask[0][2].fill_(false);  // a row without keys (its index repeats 2, as padding does)
  mask[1][0][0] = false;
  const torch::Tensor out = attention(query, key, index, embedding, mask);

  std::map<std::string, torch::Tensor> p;
  for (const auto& kv : attention->named_parameters()) p[kv.key()] = kv.value().detach();
  auto linear = [&](const std::string& m, const torch::Tensor& x) {
    return torch::matmul(p[m + ".weight"], x) + (p.count(m + ".bias") ? p[m + ".bias"] : torch::zeros({H}));
  };
  torch::NoGradGuard no_grad;
  for (int64_t g = 0; g < G; ++g)
    for (int64_t i = 0; i < Q; ++i) {
      const torch::Tensor q = linear("q", query[g][i]);
      torch::Tensor mixed = torch::zeros({H});
      for (int64_t hd = 0; hd < heads; ++hd) {
        std::vector<double> score(Kn), weight(Kn, 0.0);
        std::vector<torch::Tensor> value(Kn);
        double best = -1e300, total = 0.0;
        for (int64_t n = 0; n < Kn; ++n) {
          const int64_t j = index[g][i][n].item<int64_t>();
          const torch::Tensor kij = linear("k", key[g][j]) + linear("rel_k", embedding[g][i][n]);
          value[n] = (linear("v", key[g][j]) + linear("rel_v", embedding[g][i][n])).narrow(0, hd * d, d);
          score[n] = (q.narrow(0, hd * d, d) * kij.narrow(0, hd * d, d)).sum().item<double>() / std::sqrt(double(d));
          if (mask[g][i][n].item<bool>()) best = std::max(best, score[n]);
        }
        for (int64_t n = 0; n < Kn; ++n)
          if (mask[g][i][n].item<bool>()) total += weight[n] = std::exp(score[n] - best);
        for (int64_t n = 0; n < Kn; ++n)
          if (total > 0.0) mixed.narrow(0, hd * d, d) += (weight[n] / total) * value[n];
      }
      const torch::Tensor expected = linear("out", mixed);
      EXPECT_TRUE(torch::allclose(out[g][i], expected, 1e-5, 1e-5)) << "group " << g << " query " << i << "\n"
                                                                      << out[g][i] << "\n" << expected;
    }
}

TEST(TokenModel, EachStepCarriesTheSignalAndTheLaneAheadAndTheModelReadsThem) {
  // A start at a traffic light: every valid step of every slot carries what
  // SignalLocator says at its logged pose (the ego along its route), and the
  // logits change with it.
  GeneratorConfig cfg;
  const Scene scene =
      generate_scene(cfg, Split::kTrain, ScenarioType::kStartingStraightTrafficLightIntersectionTraversal, 11);
  ASSERT_FALSE(scene.traffic_lights.empty());
  const TokenVocabulary& vocab = fixture().vocab;
  InputOptions io;
  io.max_agents = 8;
  io.max_polygons = 64;
  const TokenBatch b = make_token_batch({&scene}, vocab, io);
  const SignalLocator signals(scene, kSignalReach);
  const std::vector<int> slots = agents_nearest_ego(scene, io.max_agents);
  int signalled = 0, on_lane = 0;
  for (size_t n = 0; n < slots.size(); ++n) {
    const Agent& a = scene.agents[slots[n]];
    if (token_type_index(a.type) < 0) continue;
    const TokenizedAgent log = tokenize_agent(vocab, a, 0);
    for (int t = 0; t < b.inputs.agent_pose.size(2); ++t) {
      const int k = t * kStepsPerToken;
      if (!a.valid[k]) continue;
      const SignalAhead expected = signals.at(log.reconstructed[k], k, n == 0);
      EXPECT_EQ(b.inputs.agent_signal[0][n][t].item<int64_t>(), expected.status) << n << " " << t;
      EXPECT_FLOAT_EQ(b.inputs.agent_signal_distance[0][n][t].item<float>(), float(expected.distance));
      const LaneFrame lane = signals.lane_at(log.reconstructed[k], n == 0);
      float want[kLaneFeatures] = {lane.on_lane ? 1.f : 0.f, float(lane.lateral / 2), float(lane.heading_error),
                                         float(lane.turn_near), float(lane.turn_far)};
      if (!lane.on_lane) std::fill(want + 1, want + kLaneFeatures, 0.f);
      for (int f = 0; f < kLaneFeatures; ++f) EXPECT_FLOAT_EQ(b.inputs.agent_lane[0][n][t][f].item<float>(), want[f]);
      on_lane += lane.on_lane;
      signalled += expected.status > 0;
    }
  }
  EXPECT_GT(signalled, 0);
  EXPECT_GT(on_lane, 0);
  EXPECT_GT(b.inputs.agent_signal[0][0].gt(0).sum().item<int64_t>(), 0) << "the ego faces the light";
  torch::NoGradGuard no_grad;
  TokenModel model = eval_model();
  ModelInputs dark = b.inputs;
  dark.agent_signal = torch::zeros_like(b.inputs.agent_signal);
  dark.agent_signal_distance = torch::zeros_like(b.inputs.agent_signal_distance);
  EXPECT_GT((model->forward(b.inputs) - model->forward(dark)).abs().max().item<float>(), 1e-4);
  ModelInputs laneless = b.inputs;
  laneless.agent_lane = torch::zeros_like(b.inputs.agent_lane);
  EXPECT_GT((model->forward(b.inputs) - model->forward(laneless)).abs().max().item<float>(), 1e-4);
}

// The lead of agent i at one step, pair by pair from its definition
// (token_model.h): the nearest bumper gap among the agents ahead whose box
// overlaps i's straight path.
std::array<float, 3> naive_lead(const ModelInputs& in, int b, int i, int t) {
  std::array<float, 3> out{0.f, float(kLeadReach / 10), 0.f};
  if (!in.agent_valid[b][i][t].item<bool>()) return out;
  auto at = [&](int n, int k) { return in.agent_pose[b][n][t][k].item<double>(); };
  const double hi = at(i, 2), vi = in.agent_speed[b][i][t].item<double>();
  double best = 1e9;
  for (int j = 0; j < in.agent_pose.size(1); ++j) {
    if (j == i || !in.agent_valid[b][j][t].item<bool>()) continue;
    const double dx = at(j, 0) - at(i, 0), dy = at(j, 1) - at(i, 1);
    const double ahead = std::cos(hi) * dx + std::sin(hi) * dy, side = std::cos(hi) * dy - std::sin(hi) * dx;
    const double li = in.agent_size[b][i][0].item<double>(), lj = in.agent_size[b][j][0].item<double>();
    const double wi = in.agent_size[b][i][1].item<double>(), wj = in.agent_size[b][j][1].item<double>();
    const double gap = std::max(0.0, ahead - (li + lj) / 2);
    if (ahead <= 0 || std::abs(side) >= (wi + wj) / 2 + kLeadLateralMargin || gap > kLeadReach || gap >= best) continue;
    best = gap;
    const double along = in.agent_speed[b][j][t].item<double>() * std::cos(at(j, 2) - hi);
    out = {1.f, float(gap / 10), float((vi - along) / 10)};
  }
  return out;
}

TEST(TokenModel, LeadFeaturesOfAHandMadeQueue) {
  // Three cars on the x axis heading +x (4.5 x 2 m): 0 at x = 0 (10 m/s), 1 at
  // x = 14.5 (4 m/s), 2 at x = 30 (0 m/s); 3 beside 0 in the next lane (y =
  // 4.5), 4 behind 2 but 1.6 m to the side (inside 2 + 0.5 m), heading
  // -x at 2 m/s; 5 invalid right ahead of 0.
  ModelInputs in = allocate_inputs(1, 6, 1, 0);
  const float pose[6][3] = {{0, 0, 0}, {14.5f, 0, 0}, {30, 0, 0}, {0, 4.5f, 0}, {22, 1.6f, float(M_PI)}, {6, 0, 0}};
  const float speed[6] = {10, 4, 0, 8, 2, 0};
  for (int n = 0; n < 6; ++n) {
    for (int k = 0; k < 3; ++k) in.agent_pose[0][n][0][k] = pose[n][k];
    in.agent_speed[0][n][0] = speed[n];
    in.agent_size[0][n][0] = 4.5f;
    in.agent_size[0][n][1] = 2.f;
    in.agent_valid[0][n][0] = n != 5;
  }
  const torch::Tensor f = lead_agent_features(in);
  ASSERT_EQ(f.sizes(), (std::vector<int64_t>{1, 6, 1, kLeadFeatures}));
  auto expect = [&](int n, float has, float gap, float closing) {
    EXPECT_FLOAT_EQ(f[0][n][0][0].item<float>(), has) << n;
    EXPECT_NEAR(f[0][n][0][1].item<float>(), gap / 10, 1e-6) << n;
    EXPECT_NEAR(f[0][n][0][2].item<float>(), closing / 10, 1e-6) << n;
  };
  expect(0, 1, 10.0f, 6.0f);    // 1: 14.5 - 4.5 = 10 m, closing 10 - 4
  expect(1, 1, 3.0f, 6.0f);     // 4 (oncoming, 22 - 14.5 - 4.5 = 3 m) before 2 (11 m): 4 - (-2)
  expect(2, 0, 40.0f, 0.0f);    // nothing ahead of the last car
  expect(3, 0, 40.0f, 0.0f);    // the next lane is not its path
  expect(4, 1, 3.0f, 6.0f);     // heading -x, 1 is 3 m ahead of it: 2 - 4 cos(pi)
  expect(5, 0, 40.0f, 0.0f);    // invalid
}

TEST(TokenModel, LeadFeaturesEqualTheNaivePairLoop) {
  const ModelInputs& in = fixture().batch.inputs;
  const torch::Tensor f = lead_agent_features(in);
  int leads = 0;
  for (int b = 0; b < in.agent_pose.size(0); ++b)
    for (int n = 0; n < in.agent_pose.size(1); ++n)
      for (int t = 0; t < in.agent_pose.size(2); ++t) {
        const std::array<float, 3> e = naive_lead(in, b, n, t);
        for (int k = 0; k < 3; ++k) EXPECT_NEAR(f[b][n][t][k].item<float>(), e[k], 1e-4) << b << " " << n << " " << t;
        leads += e[0] > 0;
      }
  EXPECT_GT(leads, 0);
  // The motion MLP reads them after the four motion inputs, then the lane frame.
  auto motion_inputs = [](bool lead, bool lane) {
    TokenModelOptions o = tiny_options();
    o.lead_input = lead;
    o.lane_input = lane;
    return TokenModel(o)->named_parameters()["motion_mlp.0.weight"].size(1);
  };
  EXPECT_EQ(motion_inputs(true, true), 4 + kLeadFeatures + kLaneFeatures);
  EXPECT_EQ(motion_inputs(false, true), 4 + kLaneFeatures);
  EXPECT_EQ(motion_inputs(true, false), 4 + kLeadFeatures);
  EXPECT_EQ(motion_inputs(false, false), 4);
}

TEST(TokenModel, TrainingMapsAlongTheEgoPathLeaveNoEgoStepWithoutRoad) {
  // With few polygons, those nearest to the ego at the history end are out
  // of map-attention reach once it has driven on; those nearest to its
  // logged path are not.
  const testing::TokenFixture& f = fixture();
  InputOptions io;
  io.max_agents = 4;
  io.max_polygons = 12;
  const TokenModelOptions o = tiny_options();
  auto blind_ego_steps = [&](const TokenBatch& b) {
    const Neighbourhoods nb = find_neighbourhoods(b.inputs, o);
    const int64_t B = b.inputs.agent_pose.size(0), N = b.inputs.agent_pose.size(1), T = b.inputs.agent_pose.size(2);
    const torch::Tensor seen = nb.map_mask.any(-1).reshape({B, N, T}).select(1, 0);
    return (b.inputs.agent_valid.select(1, 0) & ~seen).sum().item<int64_t>();
  };
  int64_t before = 0, after = 0;
  for (const Scene& scene : f.scenes) {
    before += blind_ego_steps(make_token_batch({&scene}, f.vocab, io));
    io.map_along_ego_path = true;
    after += blind_ego_steps(make_token_batch({&scene}, f.vocab, io));
    io.map_along_ego_path = false;
  }
  EXPECT_GT(before, 0);
  EXPECT_EQ(after, 0);
}

TEST(RouteAnchors, EveryFiveMetresFromTheNearestRoutePointOn) {
  // Two route lanes along +x, 0..50 m and 50..100 m, centreline points every
  // 10 m, and a third lane off the route.
  Scene scene;
  auto lane = [](double x0, double x1, double y) {
    Lane l;
    for (double x = x0; x <= x1 + 1e-9; x += 10.0) l.centerline.push_back({float(x), float(y)});
    return l;
  };
  scene.map.lanes = {lane(0, 50, 0), lane(50, 100, 0), lane(0, 100, 30)};
  scene.route = {0, 1};
  const std::vector<Vec2> a = route_anchors(scene, {12.0, 3.0}, 20.0);
  const std::vector<double> xs{12, 17, 22, 27, 32};
  ASSERT_EQ(a.size(), xs.size());
  for (size_t i = 0; i < xs.size(); ++i) {
    EXPECT_NEAR(a[i].x, xs[i], 1e-9) << i;
    EXPECT_NEAR(a[i].y, 0.0, 1e-9) << i;
  }
  // Across the lane joint (the shared point at 50 m counts once), and no
  // further than the route's end.
  const std::vector<Vec2> end = route_anchors(scene, {88.0, -1.0}, 50.0);
  ASSERT_EQ(end.size(), 3u);
  EXPECT_NEAR(end[0].x, 88.0, 1e-9);
  EXPECT_NEAR(end[1].x, 93.0, 1e-9);
  EXPECT_NEAR(end[2].x, 98.0, 1e-9);
  EXPECT_NEAR(route_anchors(scene, {40.0, 0.0}, 15.0).back().x, 55.0, 1e-9);
  EXPECT_TRUE(route_anchors(scene, {12.0, 3.0}, 0.0).empty());
  scene.route.clear();
  EXPECT_TRUE(route_anchors(scene, {12.0, 3.0}, 20.0).empty());
}

TEST(TokenModel, RouteAheadMapsReadNoLoggedFuture) {
  // The polygons along the route ahead are chosen from the ego's pose now:
  // a different logged future leaves them as they are (the along-path
  // selection changes with it), and they differ from the nearest-only ones.
  const testing::TokenFixture& f = fixture();
  InputOptions near, route;
  near.max_polygons = route.max_polygons = 12;
  route.map_route_ahead = 120.0;
  int differs = 0;
  for (const Scene& scene : f.scenes) {
    ModelInputs a = allocate_inputs(1, 1, 1, 12), b = allocate_inputs(1, 1, 1, 12), c = allocate_inputs(1, 1, 1, 12);
    fill_map_inputs(scene, scene.history_steps, near, 0, &a);
    fill_map_inputs(scene, scene.history_steps, route, 0, &b);
    Scene other = scene;
    for (size_t k = scene.history_steps + 1; k < other.ego().states.size(); ++k) {
      other.agents[0].states[k].x += 40.0f;
      other.agents[0].states[k].y -= 25.0f;
    }
    fill_map_inputs(other, scene.history_steps, route, 0, &c);
    EXPECT_TRUE(b.map_pose.equal(c.map_pose));
    EXPECT_TRUE(b.map_points.equal(c.map_points));
    differs += !a.map_pose.equal(b.map_pose);
  }
  EXPECT_GT(differs, 0);
}

TEST(TokenModel, ShapesAndInputLayout) {
  const TokenBatch& b = fixture().batch;
  const int64_t B = 2, N = b.inputs.agent_pose.size(1), T = 40;
  EXPECT_EQ(b.inputs.agent_pose.sizes(), (std::vector<int64_t>{B, N, T, 3}));
  EXPECT_EQ(b.target.sizes(), (std::vector<int64_t>{B, N, T}));
  EXPECT_EQ(b.inputs.map_points.sizes(), (std::vector<int64_t>{B, 64, kPolygonPoints, 2}));
  // The token fed at step t is the target of step t - 1.
  EXPECT_TRUE(b.inputs.agent_token.narrow(2, 1, T - 1).equal(b.target.narrow(2, 0, T - 1)));
  EXPECT_EQ(b.inputs.role[0][0].item<int64_t>(), int64_t(Role::kEgo));
  EXPECT_EQ(b.inputs.role[0][1].item<int64_t>(), int64_t(Role::kBackground));
  torch::manual_seed(0);
  TokenModel model(tiny_options());
  const torch::Tensor logits = model->forward(b.inputs);
  EXPECT_EQ(logits.sizes(), (std::vector<int64_t>{B, N, T, 64}));
  EXPECT_TRUE(torch::isfinite(logits).all().item<bool>());
}

TEST(TokenModel, PaddedAgentsAndPolygonsChangeNothing) {
  const TokenBatch& b = fixture().batch;
  torch::NoGradGuard no_grad;
  TokenModel model = eval_model();
  const torch::Tensor ref = model->forward(b.inputs);
  // Append a padding slot full of junk (not valid) and a junk invalid polygon.
  ModelInputs in = clone(b.inputs);
  auto pad = [](const torch::Tensor& t, int dim, double value) {
    std::vector<int64_t> shape = t.sizes().vec();
    shape[dim] = 1;
    return torch::cat({t, torch::full(shape, value, t.options())}, dim);
  };
  in.agent_pose = pad(in.agent_pose, 1, 3.0);
  in.agent_speed = pad(in.agent_speed, 1, 7.0);
  in.agent_size = pad(in.agent_size, 1, 2.0);
  in.agent_type = pad(in.agent_type, 1, 1);
  in.agent_token = pad(in.agent_token, 1, 5);
  in.agent_valid = pad(in.agent_valid, 1, 0);
  in.agent_signal = pad(in.agent_signal, 1, 3);
  in.agent_signal_distance = pad(in.agent_signal_distance, 1, 12.0);
  in.agent_lane = pad(in.agent_lane, 1, 0.7);
  in.role = pad(in.role, 1, 2);
  in.map_points = pad(in.map_points, 1, 1.0);
  in.map_pose = pad(in.map_pose, 1, 0.5);
  in.map_type = pad(in.map_type, 1, 2);
  in.map_speed = pad(in.map_speed, 1, 9.0);
  in.map_route = pad(in.map_route, 1, 1);
  in.map_valid = pad(in.map_valid, 1, 0);
  const torch::Tensor out = model->forward(in).narrow(1, 0, ref.size(1));
  const torch::Tensor valid = b.inputs.agent_valid.unsqueeze(-1).expand_as(ref);
  EXPECT_LT((out - ref).abs().masked_select(valid).max().item<float>(), 1e-5);
}

TEST(TokenModel, AllBackgroundRolesGiveTheRoleFreeLogits) {
  const TokenBatch& b = fixture().batch;
  torch::manual_seed(0);
  TokenModel with_roles(tiny_options());
  TokenModelOptions plain_options = tiny_options();
  plain_options.role_embeddings = false;
  TokenModel plain(plain_options);
  {
    torch::NoGradGuard no_grad;
    const auto source = with_roles->named_parameters();
    for (auto& p : plain->named_parameters()) p.value().copy_(source[p.key()]);
  }
  ModelInputs in = clone(b.inputs);
  in.role.fill_(int64_t(Role::kBackground));
  torch::NoGradGuard no_grad;
  EXPECT_TRUE(with_roles->forward(in).equal(plain->forward(in)));
  // And the roles do matter once they differ from bg.
  in.role.fill_(int64_t(Role::kAttacker));
  testing::randomize_role_embeddings(with_roles);
  EXPECT_FALSE(with_roles->forward(in).equal(plain->forward(in)));
}

TEST(TokenModel, AFutureTokenCannotChangeAnEarlierLogit) {
  const TokenBatch& b = fixture().batch;
  torch::NoGradGuard no_grad;
  TokenModel model = eval_model();
  const torch::Tensor ref = model->forward(b.inputs);
  const int64_t t0 = 20;
  ModelInputs in = clone(b.inputs);
  // Change everything of every agent from step t0 on.
  in.agent_token.narrow(2, t0, in.agent_token.size(2) - t0).fill_(3);
  in.agent_pose.narrow(2, t0, in.agent_pose.size(2) - t0).add_(2.5);
  in.agent_speed.narrow(2, t0, in.agent_speed.size(2) - t0).add_(4.0);
  const torch::Tensor out = model->forward(in);
  EXPECT_LT((out.narrow(2, 0, t0) - ref.narrow(2, 0, t0)).abs().max().item<float>(), 1e-5);
  EXPECT_GT((out.narrow(2, t0, 1) - ref.narrow(2, t0, 1)).abs().max().item<float>(), 1e-3);
}

TEST(TokenModel, LossDecreasesOnATinyFixedBatch) {
  const TokenBatch& b = fixture().batch;
  torch::manual_seed(0);
  TokenModel model(tiny_options());
  torch::optim::AdamW opt(model->parameters(), torch::optim::AdamWOptions(3e-3));
  const torch::Tensor target = b.target.reshape({-1});
  double first = 0.0, last = 0.0;
  for (int step = 0; step < 30; ++step) {
    const torch::Tensor logits = model->forward(b.inputs).reshape({target.size(0), -1});
    const torch::Tensor loss = torch::nn::functional::cross_entropy(
        logits, target, torch::nn::functional::CrossEntropyFuncOptions().ignore_index(-1));
    opt.zero_grad();
    loss.backward();
    opt.step();
    if (step == 0) first = loss.item<double>();
    last = loss.item<double>();
  }
  EXPECT_LT(last, 0.7 * first);
}

}  // namespace
}  // namespace awm

namespace awm {
namespace {

TEST(TokenModel, KvCachedStepsEqualTheFullCausalPass) {
  for (bool ego_history : {true, false}) {
  const TokenBatch& b = fixture().batch;
  torch::NoGradGuard no_grad;
  TokenModelOptions o = tiny_options();
  o.ego_history = ego_history;
  o.ego_tokens = ego_history;
  TokenModel model = eval_model(o);
  const torch::Tensor full = model->forward(b.inputs);  // [B, N, T, V]
  const int64_t N = b.inputs.agent_pose.size(1), T = full.size(2);
  StepCache cache = model->begin_steps(b.inputs, N);
  double worst = 0.0;
  for (int64_t t = 0; t < T; ++t) {
    const ModelInputs in = b.inputs.narrow_steps(t, 1);
    const torch::Tensor logits = model->step(in, &cache);  // [B, N, V]
    const torch::Tensor valid = in.agent_valid.squeeze(2).unsqueeze(-1).expand_as(logits);
    worst = std::max(worst, (logits - full.select(2, t)).abs().masked_select(valid).max().item<double>());
  }
  EXPECT_LT(worst, 1e-4) << "ego history " << ego_history;
  }
}

TEST(TokenModel, WithoutEgoTokensTheEgosTokensAreNoInput) {
  // Other tokens for the ego at every step: nothing changes without ego
  // tokens, the logits change with them; the other agents' tokens still count.
  const TokenBatch& b = fixture().batch;
  torch::NoGradGuard no_grad;
  ModelInputs ego_moved = clone(b.inputs), other_moved = clone(b.inputs);
  ego_moved.agent_token.select(1, 0).fill_(7);
  other_moved.agent_token.select(1, 1).fill_(7);
  for (bool ego_tokens : {false, true}) {
    TokenModelOptions o = tiny_options();
    o.ego_tokens = ego_tokens;
    TokenModel model = eval_model(o);
    const torch::Tensor a = model->forward(b.inputs);
    EXPECT_EQ(torch::equal(a, model->forward(ego_moved)), !ego_tokens);
    EXPECT_FALSE(torch::equal(a, model->forward(other_moved)));
  }
}

TEST(TokenModel, WithoutEgoHistoryTheEgosPastDoesNotReachItsLogits) {
  // One block: the ego's logits at step t come from its step t, the map and
  // the other agents at t. Without ego history, moving the ego's earlier
  // steps changes nothing there; with it, they do.
  const TokenBatch& b = fixture().batch;
  torch::NoGradGuard no_grad;
  const int64_t t = 6;
  ModelInputs moved = clone(b.inputs);
  moved.agent_pose.select(1, 0).narrow(1, 0, t).add_(1.5);
  moved.agent_speed.select(1, 0).narrow(1, 0, t).add_(3.0);
  moved.agent_token.select(1, 0).narrow(1, 0, t).fill_(5);
  ASSERT_TRUE(b.inputs.agent_valid.select(1, 0).narrow(1, 0, t + 1).all().item<bool>());
  for (bool ego_history : {false, true}) {
    TokenModelOptions o = tiny_options();
    o.blocks = 1;
    o.ego_history = ego_history;
    TokenModel model = eval_model(o);
    const torch::Tensor a = model->forward(b.inputs).select(1, 0).select(1, t);  // [B, V]: slot 0 at step t
    const torch::Tensor c = model->forward(moved).select(1, 0).select(1, t);
    const double change = (a - c).abs().max().item<double>();
    if (ego_history)
      EXPECT_GT(change, 1e-3);
    else
      EXPECT_LT(change, 1e-6);
  }
}

TEST(TokenModel, PrefillHoldsTheCacheOfSteppingThroughTheHistory) {
  // One causal pass over the first H steps leaves the cache that stepping
  // through them leaves: the steps after it give the same logits. H below
  // and above the temporal window; with 3 blocks and a window of 3 the
  // prefill computes block 0 on the last 7 steps of 12 and block 1 on the
  // last 5, so a step it skips but should not have shows here.
  const TokenBatch& b = fixture().batch;
  torch::NoGradGuard no_grad;
  const int64_t N = b.inputs.agent_pose.size(1);
  auto steps = [&](int64_t first, int64_t count) { return b.inputs.narrow_steps(first, count); };
  for (const auto& [blocks, window] : std::vector<std::pair<int, int>>{{2, 8}, {3, 3}}) {
    TokenModelOptions o = tiny_options();
    o.blocks = blocks;
    o.temporal_window = window;
    TokenModel model = eval_model(o);
    for (int64_t H : {3, 12}) {
      const std::string where = std::to_string(blocks) + " blocks, window " + std::to_string(window) + ", H " +
                                std::to_string(H);
      StepCache stepped = model->begin_steps(b.inputs, N);
      for (int64_t t = 0; t < H; ++t) model->step(steps(t, 1), &stepped);
      StepCache filled = model->prefill(steps(0, H));
      EXPECT_EQ(filled.steps, stepped.steps);
      EXPECT_TRUE(torch::equal(filled.valid, stepped.valid)) << where;
      EXPECT_TRUE(torch::allclose(filled.pose, stepped.pose)) << where;
      for (size_t i = 0; i < filled.blocks.size(); ++i)
        EXPECT_TRUE(torch::allclose(filled.blocks[i].temporal_k, stepped.blocks[i].temporal_k, 1e-5, 1e-5))
            << where << " block " << i;
      for (int64_t t = H; t < H + 3; ++t) {
        const torch::Tensor a = model->step(steps(t, 1), &stepped), c = model->step(steps(t, 1), &filled);
        EXPECT_LT((a - c).abs().max().item<double>(), 1e-4) << where << " " << t;
      }
      // And the same logits as the full causal pass over H + 1 steps.
      const torch::Tensor full = model->forward(steps(0, H + 1)).select(2, H);
      StepCache again = model->prefill(steps(0, H));
      EXPECT_LT((model->step(steps(H, 1), &again) - full).abs().max().item<double>(), 1e-4) << where;
    }
  }
}

TEST(RelativeAttention, BroadcastAndBatchedPairProductsAgree) {
  // Large calls multiply the per-pair terms with bmm, small ones broadcast:
  // one group at a time (broadcast) equals all groups at once (bmm).
  torch::manual_seed(5);
  const int64_t G = 40, Q = 70, K = 9, Kn = 8, H = 48;
  ASSERT_GT(G * Q * Kn * H, int64_t(1) << 20);
  ASSERT_LE(Q * Kn * H, int64_t(1) << 20);
  RelativeAttention attention(H, 4);
  torch::NoGradGuard no_grad;
  const torch::Tensor query = torch::randn({G, Q, H}), key = torch::randn({G, K, H});
  const torch::Tensor index = torch::randint(K, {G, Q, Kn}, torch::kInt64);
  const torch::Tensor embedding = torch::randn({G, Q, Kn, H});
  const torch::Tensor mask = torch::rand({G, Q, Kn}) > 0.2;
  const torch::Tensor all = attention(query, key, index, embedding, mask);
  for (int64_t g = 0; g < G; g += 13) {
    const torch::Tensor one = attention(query.narrow(0, g, 1), key.narrow(0, g, 1), index.narrow(0, g, 1),
                                        embedding.narrow(0, g, 1), mask.narrow(0, g, 1));
    EXPECT_TRUE(torch::allclose(one, all.narrow(0, g, 1), 1e-5, 1e-5)) << g;
  }
}

TEST(TokenModel, AttackersStartAsBackground) {
  // With trained-looking role rows an all-atk scene differs from an all-bg
  // one; after Stage A's initialisation the two are bitwise equal.
  const TokenBatch& b = fixture().batch;
  torch::NoGradGuard no_grad;
  TokenModel model = eval_model();
  testing::randomize_role_embeddings(model);
  ModelInputs bg = b.inputs, atk = b.inputs;
  bg.role = b.inputs.role.clone();
  atk.role = b.inputs.role.clone();
  atk.role.narrow(1, 1, atk.role.size(1) - 1).fill_(static_cast<int64_t>(Role::kAttacker));
  EXPECT_FALSE(torch::equal(model->forward(bg), model->forward(atk)));
  model->init_attacker_from_background();
  EXPECT_TRUE(torch::equal(model->forward(bg), model->forward(atk)));
  TokenModelOptions no_roles = tiny_options();
  no_roles.role_embeddings = false;
  EXPECT_THROW(TokenModel(no_roles)->init_attacker_from_background(), std::logic_error);
}

TEST(TokenModel, TrainingOnlyTheAttackerRowsLeavesTheBackgroundAsPiPred) {
  // Stage A's optimiser moves the atk rows only: after steps that push
  // logits of attackers and background, an all-bg scene gives pi_pred's logits bitwise, an
  // all-atk one does not.
  const TokenBatch& b = fixture().batch;
  TokenModel model = eval_model();
  testing::randomize_role_embeddings(model);
  model->init_attacker_from_background();
  ModelInputs bg = b.inputs, atk = b.inputs;
  atk.role = b.inputs.role.clone();
  atk.role.narrow(1, 1, atk.role.size(1) - 1).fill_(static_cast<int64_t>(Role::kAttacker));
  torch::Tensor before;
  {
    torch::NoGradGuard no_grad;
    before = model->forward(bg);
  }
  torch::optim::AdamW opt(model->train_attacker_rows_only(), torch::optim::AdamWOptions(1e-2).weight_decay(0.0));
  for (int i = 0; i < 3; ++i) {
    opt.zero_grad();
    // Both scenes in the loss: the bg and ego rows get gradients the hook must drop.
    const torch::Tensor loss = model->forward(atk).select(-1, 0).mean() + model->forward(bg).select(-1, 1).mean();
    loss.backward();
    opt.step();
  }
  torch::NoGradGuard no_grad;
  EXPECT_TRUE(torch::equal(model->forward(bg), before));
  EXPECT_FALSE(torch::equal(model->forward(atk), before));
  for (const auto& p : model->named_parameters()) {
    const bool role_table = p.key().find("e_agent") != std::string::npos || p.key().find("e_dec") != std::string::npos;
    if (!role_table) {
      EXPECT_FALSE(p.value().requires_grad()) << p.key();
    }
  }
}

TEST(TokenModel, ForwardWithFeaturesGivesTheLogitsAndTheAgentFeatures) {
  const TokenBatch& b = fixture().batch;
  torch::NoGradGuard no_grad;
  TokenModel model = eval_model();
  const auto [logits, features] = model->forward_with_features(b.inputs);
  EXPECT_TRUE(torch::equal(logits, model->forward(b.inputs)));
  const auto s = b.inputs.agent_pose.sizes();
  EXPECT_EQ(features.sizes(), (std::vector<int64_t>{s[0], s[1], s[2], tiny_options().hidden}));
  // They are what the decoder reads: decoding them gives the logits.
  const auto decoder = std::dynamic_pointer_cast<RoleEmbeddedDecoderImpl>(model->named_children()["decoder"]);
  ASSERT_TRUE(decoder);
  EXPECT_TRUE(torch::equal(decoder->decode(features, b.inputs.role, b.inputs.agent_type), logits));
}

TEST(TokenModel, ThePlannersViewHidesTheAttackers) {
  // One agent attacks. The world model's inputs say so, the planner's view
  // says bg, and the planner drives as if nobody attacked while the world
  // model's agents change what they do.
  const testing::TokenFixture& f = fixture();
  torch::manual_seed(0);
  TokenModel planner(tiny_options()), world(tiny_options());
  testing::randomize_role_embeddings(planner);
  testing::randomize_role_embeddings(world);
  InputOptions io;
  io.max_polygons = 64;
  std::vector<Role> attack(f.scenes[0].agents.size(), Role::kBackground);
  attack[0] = Role::kEgo;
  attack[1] = Role::kAttacker;
  const RolloutBatch plain = RolloutBatch::make({&f.scenes[0]}, 1);
  const RolloutBatch attacked = RolloutBatch::make({&f.scenes[0]}, 1, {attack});
  EXPECT_EQ(RolloutInputs(attacked, f.vocab, io).history(0, 4).role[0][1].item<int64_t>(), int64_t(Role::kAttacker));
  EXPECT_EQ(RolloutInputs(attacked, f.vocab, planner_view(io)).history(0, 4).role[0][1].item<int64_t>(),
            int64_t(Role::kBackground));
  ConstantVelocityTokenPolicy cv(f.vocab);
  auto ego_log_probs = [&](const RolloutBatch& batch, const InputOptions& view) {
    LearnedTokenPolicy p(planner, f.vocab, view);
    const RolloutRecord r = rollout(batch, f.vocab, p, cv, 6, 3);
    return std::vector<float>(r.log_probs.begin(), r.log_probs.begin() + 6);
  };
  EXPECT_EQ(ego_log_probs(plain, planner_view(io)), ego_log_probs(attacked, planner_view(io)));
  EXPECT_NE(ego_log_probs(plain, io), ego_log_probs(attacked, io)) << "the role input reaches the ego's logits";
}

TEST(TokenModel, BranchesWithOneRoleTableRollOutAlikeWhereverTheySit) {
  // The learned world model, attackers sampling at top-5 and the background
  // greedy: the branch (scene 0, sample 0, agent 1 attacking) gives the same
  // tokens and states first in a batch of two and third in a batch of four.
  // The log-probabilities agree to float rounding: BLAS does not promise
  // bitwise equal rows for matrices of other heights.
  const testing::TokenFixture& f = fixture();
  torch::manual_seed(0);
  TokenModel world(tiny_options());
  testing::randomize_role_embeddings(world);
  InputOptions io;
  io.max_polygons = 64;
  SamplingOptions greedy, top5;
  greedy.greedy = true;
  top5.top_k = 5;
  LearnedTokenPolicy policy(world, f.vocab, io, greedy);
  policy.set_role_sampling(Role::kAttacker, top5);
  const std::vector<Role> attack{Role::kEgo, Role::kAttacker};
  const std::vector<Role> other{Role::kEgo, Role::kBackground, Role::kAttacker};
  const Scene *s0 = &f.scenes[0], *s1 = &f.scenes[1];
  const RolloutBatch a = RolloutBatch::from_branches({{s0, 0, 0, attack}, {s1, 0, 0, {}}});
  const RolloutBatch b = RolloutBatch::from_branches({{s1, 0, 1, other}, {s1, 0, 0, {}}, {s0, 0, 0, attack}, {s0, 1, 0, attack}});
  ASSERT_EQ(a.N, b.N);
  const RolloutRecord ra = rollout(a, f.vocab, policy, policy, 6, 9), rb = rollout(b, f.vocab, policy, policy, 6, 9);
  EXPECT_EQ(rb.branch, (std::vector<int>{1, 0, 0, 0}));
  const size_t slots = size_t(a.N), T = 6, K = 5 * T + 1;
  auto row = [&](const auto& v, int r, size_t per) { return std::vector(v.begin() + r * slots * per, v.begin() + (r + 1) * slots * per); };
  EXPECT_EQ(row(ra.tokens, 0, T), row(rb.tokens, 2, T));
  const auto la = row(ra.log_probs, 0, T), lb = row(rb.log_probs, 2, T);
  for (size_t i = 0; i < la.size(); ++i) EXPECT_NEAR(la[i], lb[i], 1e-5) << i;
  const auto sa = row(ra.states, 0, K), sb = row(rb.states, 2, K);
  for (size_t i = 0; i < sa.size(); ++i)
    ASSERT_TRUE(sa[i].x == sb[i].x && sa[i].y == sb[i].y && sa[i].heading == sb[i].heading) << i;
  // The attacker samples: its two samples differ; the greedy background of
  // a branch without attackers is the all-greedy policy's.
  EXPECT_NE(std::vector(rb.tokens.begin() + (2 * slots + 1) * T, rb.tokens.begin() + (2 * slots + 2) * T),
            std::vector(rb.tokens.begin() + (3 * slots + 1) * T, rb.tokens.begin() + (3 * slots + 2) * T));
  LearnedTokenPolicy all_greedy(world, f.vocab, io, greedy);
  EXPECT_EQ(row(rollout(a, f.vocab, all_greedy, all_greedy, 6, 9).tokens, 1, T), row(ra.tokens, 1, T));
}

TEST(TokenModel, GreedySamplesTakeTheArgmaxAndTheOthersSample) {
  // Two scenes x two samples; sample 0 of each group decodes greedily.
  const testing::TokenFixture& f = fixture();
  torch::manual_seed(0);
  TokenModel model(tiny_options());
  InputOptions io;
  io.max_polygons = 64;
  SamplingOptions mixed, greedy;
  mixed.greedy_samples = 1;
  greedy.greedy = true;
  LearnedTokenPolicy policy(model, f.vocab, io, mixed), all_greedy(model, f.vocab, io, greedy);
  const RolloutBatch batch = RolloutBatch::make({&f.scenes[0], &f.scenes[1]}, 2);
  const RolloutRecord a = rollout(batch, f.vocab, policy, policy, 6, 11), b = rollout(batch, f.vocab, policy, policy, 6, 12);
  const RolloutRecord g = rollout(batch, f.vocab, all_greedy, all_greedy, 6, 11);
  const size_t per = size_t(batch.N) * 6;
  auto rows = [&](const RolloutRecord& r, int b) {
    return std::vector<int32_t>(r.tokens.begin() + b * per, r.tokens.begin() + (b + 1) * per);
  };
  for (int r : {0, 2}) {  // sample 0 of scenes 0 and 1
    EXPECT_EQ(rows(a, r), rows(g, r)) << r;
    EXPECT_EQ(rows(b, r), rows(g, r)) << r;
  }
  for (int r : {1, 3}) EXPECT_NE(rows(a, r), rows(b, r)) << r;  // sample 1 draws with the seed
}

TEST(TokenModel, LearnedPolicyRollsOutAndSharesRandomNumbers) {
  const testing::TokenFixture& f = fixture();
  torch::manual_seed(0);
  TokenModel model(tiny_options());
  InputOptions io;
  io.max_polygons = 64;
  LearnedTokenPolicy policy(model, f.vocab, io);
  const RolloutBatch batch = RolloutBatch::make({&f.scenes[0], &f.scenes[1]}, 2);
  const RolloutRecord a = rollout(batch, f.vocab, policy, policy, 8, 11);
  const RolloutRecord again = rollout(batch, f.vocab, policy, policy, 8, 11);
  EXPECT_EQ(a.tokens, again.tokens);
  EXPECT_EQ(a.log_probs, again.log_probs);
  // Every alive vehicle got a token of its vocabulary with a log-probability.
  int sampled = 0;
  for (size_t i = 0; i < a.tokens.size(); ++i)
    if (a.tokens[i] >= 0) {
      ++sampled;
      EXPECT_LT(a.tokens[i], 64);
      EXPECT_LE(a.log_probs[i], 0.f);
    }
  EXPECT_GT(sampled, 20);
  // The two samples of a scene differ somewhere (sampling, not argmax).
  EXPECT_NE(a.tokens, rollout(batch, f.vocab, policy, policy, 8, 12).tokens);
}

}  // namespace
}  // namespace awm

namespace awm {
namespace {

TEST(TokenModel, AGreedyPlanWithADepartureHorizonTakesAStandingTokenOnlyAtEvenOdds) {
  // The vehicle head outputs fixed logits (weights 0): a standing token at
  // 0.6 of the mass, a moving one at 0.3, the rest spread over moving
  // tokens. Plain greedy stands at every step, and so does a horizon of 1
  // (0.6 >= 1/2); at a horizon of 2 (0.36 < 1/2) every vehicle takes the
  // moving token at every step. Pedestrians and cyclists (other heads) are
  // unaffected by the vehicle logits.
  const testing::TokenFixture& f = fixture();
  TokenModel model = eval_model();
  TokenVocabulary vocab = f.vocab;
  vocab.tokens[0][5] = straight_token(0.0);  // the fitted vocabulary may hold no standing token
  vocab.finalize();
  const std::vector<uint8_t> stands = standing_tokens(vocab.tokens[0]);
  const int V = static_cast<int>(stands.size());
  const int stand = static_cast<int>(std::find(stands.begin(), stands.end(), 1) - stands.begin());
  const int move = static_cast<int>(std::find(stands.begin(), stands.end(), 0) - stands.begin());
  ASSERT_EQ(std::count(stands.begin(), stands.end(), 1), 1);
  ASSERT_LT(move, V);
  std::vector<float> bias(64, -30.f);
  const float rest = std::log(0.1f / (V - 2));
  for (int k = 0; k < V; ++k) bias[k] = k == stand ? std::log(0.6f) : k == move ? std::log(0.3f) : rest;
  {
    torch::NoGradGuard no_grad;
    int set = 0;
    for (auto& p : model->named_parameters()) {  // as testing::randomize_role_embeddings finds its rows
      if (p.key().find("heads.0.weight") != std::string::npos) p.value().zero_(), ++set;
      if (p.key().find("heads.0.bias") != std::string::npos) p.value().copy_(torch::tensor(bias)), ++set;
    }
    ASSERT_EQ(set, 2);
  }
  InputOptions io;
  io.max_polygons = 64;
  const RolloutBatch batch = RolloutBatch::make({&f.scenes[0], &f.scenes[1]}, 1);
  const int T = 4;
  auto vehicle_tokens = [&](int horizon) {
    SamplingOptions s;
    s.greedy = true;
    s.departure_horizon = horizon;
    LearnedTokenPolicy policy(model, vocab, io, s);
    const RolloutRecord r = rollout(batch, vocab, policy, policy, T, 3);
    std::vector<int32_t> tokens;
    for (int b = 0; b < batch.B; ++b)
      for (int i = 0; i < batch.N; ++i) {
        const size_t slot = size_t(b) * batch.N + i;
        if (r.alive[slot] && batch.scenes[b]->agents[i].type == AgentType::kVehicle)
          tokens.insert(tokens.end(), r.tokens.begin() + slot * T, r.tokens.begin() + (slot + 1) * T);
      }
    return tokens;
  };
  const std::vector<int32_t> plain = vehicle_tokens(0);
  ASSERT_GT(plain.size(), 8u);
  EXPECT_EQ(plain, std::vector<int32_t>(plain.size(), stand));
  EXPECT_EQ(vehicle_tokens(1), plain);
  EXPECT_EQ(vehicle_tokens(2), std::vector<int32_t>(plain.size(), move));
}

TEST(TokenModel, TemporalPairsOfAStandingAgentDifferByTheirInterval) {
  // One agent standing at the same pose for 5 steps: its relative poses are
  // all alike, the sixth feature is -0.125 per token step back.
  ModelInputs in = clone(fixture().batch.inputs);
  in.agent_pose.narrow(2, 0, 5).copy_(torch::tensor({3.f, -2.f, 0.4f}).view({1, 1, 1, 3}).expand({2, in.agent_pose.size(1), 5, 3}));
  in.agent_valid.fill_(true);
  const TokenModelOptions o = tiny_options();
  const Neighbourhoods nb = find_neighbourhoods(in, o);
  ASSERT_EQ(nb.temporal_rel.size(-1), kTemporalFeatures);
  const torch::Tensor at4 = nb.temporal_rel[0][4];  // agent 0 at step 4, its window back to step 4 - W + 1
  for (int w = 0; w <= 4; ++w) {
    EXPECT_NEAR(at4[w][5].item<float>(), -0.125f * w, 1e-7) << w;
    EXPECT_TRUE(torch::allclose(at4[w].narrow(0, 0, kPoseFeatures), at4[0].narrow(0, 0, kPoseFeatures))) << w;
  }
  EXPECT_FALSE(torch::allclose(at4[1], at4[2]));
}

}  // namespace
}  // namespace awm
