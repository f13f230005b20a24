#include <gtest/gtest.h>

#include <filesystem>

#include "models/checkpoint.h"
#include "models/model_inputs.h"
#include "train/pretrain.h"
#include "core/run_directory.h"
#include "scenario/scenario_generator.h"
#include "tests/planner_test_support.h"

namespace awm {
namespace {

using Data = testing::TrainingData;

const Data& data() {
  static const Data d = testing::training_data(4, 2, 9, 32);
  return d;
}

ModelConfig tiny_model() { return testing::tiny_model_config(); }

PretrainConfig short_run(int steps) {
  PretrainConfig c;
  c.steps = steps;
  c.batch_scenes = 2;
  c.warmup_steps = 1;
  c.val_every = 100;
  c.val_scenes = 2;
  c.checkpoint_every = 2;
  c.threads = 1;
  return c;
}

std::string temp_root(const std::string& name) {
  const auto dir = std::filesystem::temp_directory_path() / ("awm_test_pretrain_" + name);
  std::filesystem::remove_all(dir);
  return dir.string();
}

TokenModelOptions options_of(const ModelConfig& m) { return token_model_options(m, 32); }

TEST(Pretrain, ResumingGivesTheParametersOfAnUninterruptedRun) {
  const Data& d = data();
  const std::string root = temp_root("resume");
  PretrainResult straight, resumed;
  {
    RunDirectory run(root, "straight", "");
    straight = run_pretraining(short_run(4), tiny_model(), d.vocab, d.train, d.val, run, false);
  }
  {
    RunDirectory run(root, "killed", "");
    run_pretraining(short_run(2), tiny_model(), d.vocab, d.train, d.val, run, false);
    resumed = run_pretraining(short_run(4), tiny_model(), d.vocab, d.train, d.val, run, true);
  }
  EXPECT_EQ(straight.steps_done, 4);
  EXPECT_EQ(resumed.steps_done, 4);
  TokenModel a(options_of(tiny_model())), b(options_of(tiny_model()));
  EXPECT_EQ(load_checkpoint(straight.checkpoint, a), 4);
  EXPECT_EQ(load_checkpoint(resumed.checkpoint, b), 4);
  const auto pb = b->named_parameters();
  for (const auto& p : a->named_parameters()) EXPECT_TRUE(p.value().equal(pb[p.key()])) << p.key();
  EXPECT_DOUBLE_EQ(straight.final_loss, resumed.final_loss);
  std::filesystem::remove_all(root);
}

TEST(Pretrain, CheckpointRoundTripAndMismatchedShapes) {
  const Data& d = data();
  InputOptions io;
  io.max_agents = 6;
  io.max_polygons = 32;
  const TokenBatch batch = make_token_batch({&d.train[0]}, d.vocab, io);
  const std::string path = temp_root("roundtrip") + "/model.pt";
  torch::manual_seed(3);
  TokenModel model(options_of(tiny_model()));
  save_checkpoint(path, model, nullptr, 7);
  EXPECT_EQ(read_checkpoint_options(path).hidden, 16);
  torch::manual_seed(4);
  TokenModel other(options_of(tiny_model()));
  EXPECT_EQ(load_checkpoint(path, other), 7);
  torch::NoGradGuard no_grad;
  EXPECT_TRUE(model->forward(batch.inputs).equal(other->forward(batch.inputs)));

  TokenModelOptions bigger = options_of(tiny_model());
  bigger.hidden = 32;
  bigger.vocab_size = 64;
  TokenModel wrong(bigger);
  try {
    load_checkpoint(path, wrong);
    FAIL() << "loading a checkpoint of another size must fail";
  } catch (const CheckpointError& e) {
    const std::string msg = e.what();
    EXPECT_NE(msg.find(path), std::string::npos) << msg;
    EXPECT_NE(msg.find("decoder.heads.0.weight: checkpoint [32, 16], model [64, 32]"), std::string::npos) << msg;
  }
  EXPECT_THROW(load_checkpoint(path + ".missing", other), CheckpointError);

  // A checkpoint of the first parameter layout (no meta/layout entry).
  torch::serialize::InputArchive in;
  in.load_from(path);
  torch::serialize::OutputArchive old;
  for (const std::string& key : in.keys())
    if (key != "meta/layout") {
      torch::Tensor t;
      in.read(key, t);
      old.write(key, t);
    }
  old.write("param/backbone.blocks.0.temporal.rel.0.weight", torch::zeros({16, 5}));
  const std::string old_path = path + ".layout1";
  old.save_to(old_path);
  for (auto read : {+[](const std::string& p) { read_checkpoint_options(p); },
                    +[](const std::string& p) {
                      TokenModel m(options_of(tiny_model()));
                      load_checkpoint(p, m);
                    }}) {
    try {
      read(old_path);
      FAIL() << "a layout-1 checkpoint must be refused";
    } catch (const CheckpointError& e) {
      EXPECT_NE(std::string(e.what()).find("parameter layout 1"), std::string::npos) << e.what();
    }
  }
  std::filesystem::remove_all(std::filesystem::path(path).parent_path());
}

}  // namespace
}  // namespace awm

namespace awm {
namespace {

TEST(Pretrain, EgoStateDropoutBlanksOnlyTheEgosTokensAndSpeed) {
  ModelInputs in;
  in.agent_token = torch::arange(2 * 3 * 4, torch::kInt64).reshape({2, 3, 4});
  in.agent_speed = torch::ones({2, 3, 4});
  ModelInputs all = in;
  all.agent_token = in.agent_token.clone();
  all.agent_speed = in.agent_speed.clone();
  drop_ego_state(&all, 1.0, 7, 0);
  for (int b = 0; b < 2; ++b) {
    EXPECT_TRUE((all.agent_token[b][0] == -1).all().item<bool>());
    EXPECT_TRUE((all.agent_speed[b][0] == 0).all().item<bool>());
    EXPECT_TRUE(all.agent_token[b].narrow(0, 1, 2).equal(in.agent_token[b].narrow(0, 1, 2)));
    EXPECT_TRUE(all.agent_speed[b].narrow(0, 1, 2).equal(in.agent_speed[b].narrow(0, 1, 2)));
  }
  ModelInputs none = in;
  none.agent_token = in.agent_token.clone();
  drop_ego_state(&none, 0.0, 7, 0);
  EXPECT_TRUE(none.agent_token.equal(in.agent_token));
  // About half of 400 scenes at p = 0.5, the same ones for the same seed and step.
  auto dropped = [](uint64_t seed) {
    ModelInputs m;
    m.agent_token = torch::zeros({400, 1, 1}, torch::kInt64);
    m.agent_speed = torch::ones({400, 1, 1});
    drop_ego_state(&m, 0.5, seed, 3);
    return m.agent_token.eq(-1).sum().item<int64_t>();
  };
  EXPECT_EQ(dropped(7), dropped(7));
  EXPECT_GT(dropped(7), 160);
  EXPECT_LT(dropped(7), 240);
}

}  // namespace
}  // namespace awm
