#include <gtest/gtest.h>

#include <filesystem>
#include <fstream>
#include <functional>
#include <limits>

#include "models/checkpoint.h"
#include "models/model_inputs.h"
#include "train/optimizer.h"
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

TEST(Pretrain, RelabelledScenesTrainTheEgoOnlyFromTheirHistoryEnd) {
  // Batches drawn wholly from relabelled scenes (share 1): with the history
  // end at the last token, no ego target is left and no step trains; at the
  // usual history end the same scenes train.
  const Data& d = data();
  const std::string root = temp_root("relabelled");
  PretrainConfig c = short_run(2);
  c.target = "planner";
  auto train_on = [&](int history_steps, const std::string& name) {
    std::vector<Scene> relabelled = d.train;
    for (Scene& s : relabelled) s.history_steps = history_steps;
    RunDirectory run(root, name, "");
    return run_pretraining(c, tiny_model(), d.vocab, d.train, d.val, run, false, {&relabelled, 1.0});
  };
  const int last_token = (d.train[0].num_steps / kStepsPerToken - 1) * kStepsPerToken;
  const PretrainResult none = train_on(last_token, "none");
  EXPECT_EQ(none.final_loss, 0.0) << "an ego target before the history end was scored";
  const PretrainResult usual = train_on(d.train[0].history_steps, "usual");
  EXPECT_GT(usual.final_loss, 0.0);
  c.target = "world";
  EXPECT_THROW(train_on(d.train[0].history_steps, "world"), std::invalid_argument);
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
  torch::serialize::InputArchive in = load_archive(path);
  torch::serialize::OutputArchive old;
  for (const std::string& key : in.keys())
    if (key != "meta/layout") {
      torch::Tensor t;
      in.read(key, t);
      old.write(key, t);
    }
  old.write("param/backbone.blocks.0.temporal.rel.0.weight", torch::zeros({16, 5}));
  const std::string old_path = path + ".layout1";
  save_archive(old_path, old);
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

// A learning rate of 1e30 blows the parameters up after the first update:
// the run stops at the first non-finite step with an error naming it, and
// its checkpoint is the last good one; with nonfinite = skip it finishes,
// counting the dropped steps.
TEST(Pretrain, ANonFiniteStepStopsTheRunOrIsSkipped) {
  const Data& d = data();
  const std::string root = temp_root("nonfinite");
  PretrainConfig c = short_run(6);
  c.lr = 1e30;
  c.warmup_steps = 0;
  c.checkpoint_every = 1;
  {
    RunDirectory run(root, "stop", "");
    try {
      run_pretraining(c, tiny_model(), d.vocab, d.train, d.val, run, false);
      FAIL() << "a run with lr 1e30 must hit a non-finite step";
    } catch (const NonFiniteStep& e) {
      const std::string msg = e.what();
      const size_t at = msg.find("pretrain step ");
      ASSERT_NE(at, std::string::npos) << msg;
      const int step = std::stoi(msg.substr(at + 14));
      EXPECT_GE(step, 2) << msg;
      TokenModel m(options_of(tiny_model()));
      EXPECT_EQ(load_checkpoint(run.file("checkpoint.pt"), m), step - 1);
    }
  }
  {
    RunDirectory run(root, "skip", "");
    c.nonfinite = "skip";
    const PretrainResult r = run_pretraining(c, tiny_model(), d.vocab, d.train, d.val, run, false);
    EXPECT_EQ(r.steps_done, 6);
    EXPECT_GE(r.skipped_steps, 1);
    EXPECT_LE(r.skipped_steps, 5);
  }
  std::filesystem::remove_all(root);
}

std::string checkpoint_error(const std::function<void()>& f) {
  try {
    f();
  } catch (const CheckpointError& e) {
    return e.what();
  }
  return "no error";
}

// The footer's checksum catches any changed byte before torch parses the
// archive; meta entries beyond the architecture limits and non-finite
// parameters are refused with the path; a failed write keeps the old file.
TEST(Pretrain, CheckpointIntegrity) {
  const std::string dir = temp_root("integrity");
  const std::string path = dir + "/model.pt";
  torch::manual_seed(3);
  TokenModel model(options_of(tiny_model()));
  save_checkpoint(path, model, nullptr, 7);
  std::string bytes;
  {
    std::ifstream in(path, std::ios::binary);
    bytes.assign(std::istreambuf_iterator<char>(in), {});
  }
  auto write = [&](const std::string& p, const std::string& b) { std::ofstream(p, std::ios::binary) << b; };
  auto load = [&](const std::string& p) { return checkpoint_error([&] { load_token_model(p); }); };
  EXPECT_EQ(load(path), "no error");

  for (size_t at : {size_t(100), bytes.size() / 2, bytes.size() - 30}) {
    std::string flipped = bytes;
    flipped[at] = static_cast<char>(flipped[at] ^ 0x10);
    write(dir + "/flipped.pt", flipped);
    const std::string msg = load(dir + "/flipped.pt");
    EXPECT_NE(msg.find(dir + "/flipped.pt' fails its checksum"), std::string::npos) << at << ": " << msg;
  }
  write(dir + "/truncated.pt", bytes.substr(0, bytes.size() / 3));
  EXPECT_NE(load(dir + "/truncated.pt").find("has no awm integrity footer"), std::string::npos);
  write(dir + "/empty.pt", "");
  EXPECT_NE(load(dir + "/empty.pt").find("has no awm integrity footer"), std::string::npos);
  std::string padded = bytes.substr(0, bytes.size() - 24) + "xx" + bytes.substr(bytes.size() - 24);
  write(dir + "/padded.pt", padded);
  EXPECT_NE(load(dir + "/padded.pt").find("is damaged: its footer declares"), std::string::npos);
  EXPECT_NE(load(dir).find("is not a regular file"), std::string::npos);

  // meta/blocks = 100000 would make the model allocate without bound.
  auto rewrite_meta = [&](const std::string& key, const torch::Tensor& value) {
    torch::serialize::InputArchive in = load_archive(path);
    torch::serialize::OutputArchive out;
    for (const std::string& k : in.keys()) {
      torch::Tensor t;
      in.read(k, t);
      out.write(k, k == key ? value : t);
    }
    save_archive(dir + "/meta.pt", out);
    return checkpoint_error([&] { read_checkpoint_options(dir + "/meta.pt"); });
  };
  EXPECT_NE(rewrite_meta("meta/blocks", torch::tensor(int64_t(100000))).find("meta/blocks = 100000, outside [1, 64]"),
            std::string::npos);
  EXPECT_NE(rewrite_meta("meta/temporal_window", torch::tensor(int64_t(1000000))).find("meta/temporal_window"),
            std::string::npos);
  EXPECT_NE(rewrite_meta("meta/hidden", torch::ones({3}, torch::kInt64)).find("must be one integer"),
            std::string::npos);

  // Every parameter NaN: refused, not evaluated.
  {
    torch::NoGradGuard no_grad;
    for (auto& p : model->parameters()) p.fill_(std::numeric_limits<float>::quiet_NaN());
  }
  save_checkpoint(dir + "/nan.pt", model, nullptr, 7);
  const std::string nan_msg = load(dir + "/nan.pt");
  EXPECT_NE(nan_msg.find(dir + "/nan.pt"), std::string::npos) << nan_msg;
  EXPECT_NE(nan_msg.find("holds NaN or infinite values"), std::string::npos) << nan_msg;

  // A write that fails (the parent is a file) names the path; the old file stays.
  const std::string blocked = dir + "/model.pt/inside.pt";
  EXPECT_NE(checkpoint_error([&] { save_checkpoint(blocked, model, nullptr, 1); }).find(blocked), std::string::npos);
  EXPECT_EQ(load(path), "no error");
  std::filesystem::remove_all(dir);
}

TEST(Pretrain, TokenSpeedsAreTheEndDisplacementsOverHalfASecond) {
  TokenVocabulary vocab;
  for (double l : {0.0, 1.0, 2.0, 5.0}) vocab.tokens[0].push_back(straight_token(l));
  vocab.tokens[1].push_back(straight_token(0.5));
  const torch::Tensor s = token_speeds(vocab);
  ASSERT_EQ(s.sizes(), (torch::IntArrayRef{3, 4}));
  const std::vector<float> expected = {0, 2, 4, 10, 1, 0, 0, 0, 0, 0, 0, 0};
  for (int i = 0; i < 12; ++i) EXPECT_NEAR(s.view({-1})[i].item<float>(), expected[i], 1e-5) << "entry " << i;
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
