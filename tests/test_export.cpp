#include <gtest/gtest.h>

#include <cstdlib>
#include <filesystem>

#include <unistd.h>

#include "models/checkpoint.h"
#include "models/export.h"
#include "models/learned_policy.h"
#include "models/model_inputs.h"
#include "tests/model_test_support.h"

namespace awm {
namespace {

const testing::TokenFixture& fixture() {
  static const testing::TokenFixture f = testing::token_fixture(2, 13, 48, 48);
  return f;
}

TokenModelOptions small(bool roles, bool ego_history = true) {
  TokenModelOptions o = testing::small_options(32, 4, 2, 48);
  o.role_embeddings = roles;
  o.ego_history = ego_history;
  o.ego_tokens = ego_history;
  return o;
}

TEST(Export, TorchScriptGivesTheNativeLogits) {
  for (auto [roles, ego_history] : {std::pair{true, true}, {false, true}, {true, false}}) {
    torch::manual_seed(1);
    TokenModel model(small(roles, ego_history));
    model->eval();
    torch::NoGradGuard no_grad;
    testing::randomize_role_embeddings(model);  // so that the role path is exercised too
    const ModelInputs& in = fixture().batch.inputs;
    const torch::Tensor native = model->forward(in);
    torch::jit::Module scripted = export_torchscript(model);
    EXPECT_LT((run_torchscript(scripted, in) - native).abs().max().item<float>(), 1e-5) << "roles " << roles << " ego history and tokens " << ego_history;
    // Saved and loaded again.
    const std::string path = (std::filesystem::temp_directory_path() / "awm_test_export.pt").string();
    save_torchscript(model, path);
    torch::jit::Module loaded = torch::jit::load(path);
    EXPECT_LT((run_torchscript(loaded, in) - native).abs().max().item<float>(), 1e-5);
    std::filesystem::remove(path);
  }
}

// Greedy rollouts of `model` natively and as its TorchScript export agree.
void expect_native_and_scripted_rollouts_agree(TokenModel model, const std::vector<Scene>& scenes,
                                               const TokenVocabulary& vocab, int max_polygons = 48) {
  InputOptions io;
  io.max_polygons = max_polygons;
  SamplingOptions greedy;
  greedy.greedy = true;
  LearnedTokenPolicy native(model, vocab, io, greedy);
  ScriptedTokenPolicy scripted(export_torchscript(model), vocab, io, greedy);
  const RolloutBatch batch = RolloutBatch::make({&scenes[0], &scenes[1]}, 1);
  const RolloutRecord a = rollout(batch, vocab, native, native, 6, 5);
  const RolloutRecord b = rollout(batch, vocab, scripted, scripted, 6, 5);
  EXPECT_EQ(a.tokens, b.tokens);
  for (size_t i = 0; i < a.log_probs.size(); ++i) EXPECT_NEAR(a.log_probs[i], b.log_probs[i], 1e-4) << i;
}

TEST(Export, ScriptedPolicyRollsOutLikeTheNativeOne) {
  torch::manual_seed(3);
  expect_native_and_scripted_rollouts_agree(TokenModel(small(true)), fixture().scenes, fixture().vocab);
}

TEST(Export, PoliciesReadTheMapTheirModelWasTrainedOn) {
  // The caller's options say "nearest to the ego"; the model was trained on
  // the route ahead: the native policy, the export and a checkpoint all go
  // by the model.
  TokenModelOptions o = small(true);
  o.map_route_ahead = 80.0;
  torch::manual_seed(5);
  TokenModel model(o);
  EXPECT_EQ(scripted_map_route_ahead(export_torchscript(model)), 80.0);
  EXPECT_EQ(scripted_map_route_ahead(torch::jit::Module("Old")), 0.0);  // exports before the option
  const std::string path = (std::filesystem::temp_directory_path() / "awm_test_map_route.pt").string();
  save_checkpoint(path, model, nullptr, 0);
  EXPECT_EQ(read_checkpoint_options(path).map_route_ahead, 80.0);
  EXPECT_EQ(load_token_model(path)->options().map_route_ahead, 80.0);
  std::filesystem::remove(path);
  expect_native_and_scripted_rollouts_agree(model, fixture().scenes, fixture().vocab, 12);

  const std::vector<Scene>& scenes = fixture().scenes;
  const RolloutBatch batch = RolloutBatch::make({&scenes[0], &scenes[1]}, 1);
  SamplingOptions greedy;
  greedy.greedy = true;
  InputOptions nearest, ahead;
  nearest.max_polygons = ahead.max_polygons = 12;
  ahead.map_route_ahead = 80.0;
  auto tokens = [&](TokenModel m, const InputOptions& io) {
    LearnedTokenPolicy p(m, fixture().vocab, io, greedy);
    torch::NoGradGuard no_grad;
    return rollout(batch, fixture().vocab, p, p, 6, 5).tokens;
  };
  EXPECT_EQ(tokens(model, nearest), tokens(model, ahead));
  // A model with those weights but trained on the nearest polygons reads
  // another map, and the test would see it.
  TokenModelOptions n = o;
  n.map_route_ahead = 0.0;
  TokenModel other(n);
  copy_model_state(model, other);
  EXPECT_NE(tokens(model, nearest), tokens(other, nearest));
}

TEST(Export, HistoryBeyondTheTemporalReachChangesNothing) {
  // Rollouts from 10 s into the scenes: the native policy feeds only the
  // last blocks x (window - 1) = 4 history steps, the scripted one all 20.
  std::vector<Scene> late = fixture().scenes;
  for (Scene& s : late) s.history_steps = 100;
  TokenModelOptions o = small(true);
  o.temporal_window = 3;
  torch::manual_seed(4);
  expect_native_and_scripted_rollouts_agree(TokenModel(o), late, fixture().vocab);
}

TEST(Export, PythonLoadsTheModuleAndGetsTheSameLogits) {
  if (std::system("/usr/bin/python3 -c 'import torch' >/dev/null 2>&1") != 0)
    GTEST_SKIP() << "Debian's python3-torch is not installed";
  torch::manual_seed(2);
  TokenModel model(small(true));
  model->eval();
  torch::NoGradGuard no_grad;
  const ModelInputs& in = fixture().batch.inputs;
  const auto dir = std::filesystem::temp_directory_path() / ("awm_test_export_py_" + std::to_string(::getpid()));
  std::filesystem::create_directories(dir);
  save_torchscript(model, (dir / "policy.pt").string());
  torch::jit::Module parity("Parity");
  const std::pair<const char*, const torch::Tensor*> fields[] = {
      {"agent_pose", &in.agent_pose}, {"agent_speed", &in.agent_speed}, {"agent_size", &in.agent_size},
      {"agent_type", &in.agent_type}, {"agent_token", &in.agent_token}, {"agent_valid", &in.agent_valid},
      {"agent_signal", &in.agent_signal}, {"agent_signal_distance", &in.agent_signal_distance}, {"agent_lane", &in.agent_lane},
      {"role", &in.role},             {"map_points", &in.map_points},   {"map_pose", &in.map_pose},
      {"map_type", &in.map_type},     {"map_speed", &in.map_speed},     {"map_route", &in.map_route},
      {"map_valid", &in.map_valid}};
  for (const auto& [name, t] : fields) parity.register_buffer(name, *t);
  parity.register_buffer("logits", model->forward(in));
  parity.save((dir / "parity.pt").string());
  const std::string cmd = "/usr/bin/python3 " + std::string(AWM_SOURCE_DIR) + "/scripts/check_torchscript.py " +
                          (dir / "policy.pt").string() + " " + (dir / "parity.pt").string();
  EXPECT_EQ(std::system(cmd.c_str()), 0) << cmd;
  std::filesystem::remove_all(dir);
}

}  // namespace
}  // namespace awm
