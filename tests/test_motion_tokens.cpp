#include <gtest/gtest.h>

#include <hdf5.h>

#include <algorithm>
#include <cmath>
#include <cstdio>
#include <fstream>

#include "rollout/motion_tokens.h"
#include "scenario/synthetic_scenes.h"
#include "tests/test_support.h"

namespace awm {
namespace {

// An agent along +x from the origin at `speed` for `steps` steps.
Agent straight_agent(int steps, double speed) { return awm::straight_agent(0.0, 0.0, speed, steps); }

TEST(CornerDistance, ExactValues) {
  const Pose2 p(3.0, -1.0, 0.4);
  EXPECT_DOUBLE_EQ(corner_distance(p, p, 4.0, 2.0), 0.0);
  EXPECT_NEAR(corner_distance(Pose2(0, 0, 0), Pose2(1, 0, 0), 4.0, 2.0), 1.0, 1e-12);
  // A half turn in place swaps opposite corners: each moves 2 * |(2, 1)|.
  EXPECT_NEAR(corner_distance(Pose2(0, 0, 0), Pose2(0, 0, kPi), 4.0, 2.0), 2.0 * std::sqrt(5.0), 1e-12);
  // Invariant under a common rigid motion.
  const Pose2 g(10.0, 5.0, 1.1), a(1.0, 2.0, 0.3), b(1.5, 1.0, -0.2);
  EXPECT_NEAR(corner_distance(g.compose(a), g.compose(b), 4.8, 2.0), corner_distance(a, b, 4.8, 2.0), 1e-12);
}

TEST(Tokenizer, ExactVocabularyReconstructsExactly) {
  TokenVocabulary vocab;
  vocab.tokens[0] = {straight_token(0.0), straight_token(5.0), straight_token(2.0)};
  vocab.finalize();
  const Agent a = straight_agent(101, 10.0);  // 5 m per token
  const TokenizedAgent tok = tokenize_agent(vocab, a);
  ASSERT_EQ(tok.tokens.size(), 20u);
  for (int32_t k : tok.tokens) EXPECT_EQ(k, 1);
  for (double e : tok.end_error) EXPECT_NEAR(e, 0.0, 1e-5);
  EXPECT_NEAR(tok.reconstructed[100].x, 100.0, 1e-4);
  EXPECT_NEAR(tok.reconstructed[37].x, 37.0, 1e-4);  // sub-steps come from the token poses
}

TEST(Tokenizer, AccumulatesFromTheReconstructedPoseSoErrorDoesNotDrift) {
  // 4.6 m per interval with tokens of 4 and 5 m: matching from the logged
  // pose would always pick 5 m and drift by 0.4 m per token; matching from the
  // reconstructed pose alternates and stays within half a token step.
  TokenVocabulary vocab;
  vocab.tokens[0] = {straight_token(4.0), straight_token(5.0)};
  vocab.finalize();
  const Agent a = straight_agent(101, 9.2);
  const TokenizedAgent tok = tokenize_agent(vocab, a);
  int fives = 0;
  for (size_t t = 0; t < tok.tokens.size(); ++t) {
    EXPECT_LE(tok.end_error[t], 0.5 + 1e-6) << t;
    fives += tok.tokens[t] == 1;
  }
  EXPECT_EQ(fives, 12);  // 20 tokens: 12 x 5 m + 8 x 4 m = 92 m, the logged distance
  EXPECT_NEAR(tok.reconstructed[100].x, 92.0, 1e-3);
}

TEST(Tokenizer, AHistoryEndKeepsTheWholeLogsTokensUpToIt) {
  // The 4.6 m agent alternates tokens, so each token depends on the ones
  // before it: up to step 47 the intervals ending by step 45 (tokens 0..8)
  // are the whole log's, pose for pose, and the later ones stay -1.
  TokenVocabulary vocab;
  vocab.tokens[0] = {straight_token(4.0), straight_token(5.0)};
  vocab.finalize();
  const Agent a = straight_agent(101, 9.2);
  const TokenizedAgent whole = tokenize_agent(vocab, a), history = tokenize_agent(vocab, a, 0, {}, 47);
  ASSERT_EQ(history.tokens.size(), whole.tokens.size());
  for (size_t t = 0; t < whole.tokens.size(); ++t) EXPECT_EQ(history.tokens[t], t < 9 ? whole.tokens[t] : -1) << t;
  for (int k = 0; k <= 45; ++k) EXPECT_EQ(history.reconstructed[k].x, whole.reconstructed[k].x) << k;
  EXPECT_EQ(tokenize_agent(vocab, a, 0, {}, 100).tokens, whole.tokens);
}

TEST(Tokenizer, GapsRestartFromTheLoggedPoseAndStaticAgentsHaveNoTokens) {
  TokenVocabulary vocab;
  vocab.tokens[0] = {straight_token(5.0)};
  vocab.finalize();
  Agent a = straight_agent(51, 10.0);
  a.valid[12] = 0;  // breaks intervals 2 (10..15)
  const TokenizedAgent tok = tokenize_agent(vocab, a);
  EXPECT_EQ(tok.tokens[2], -1);
  EXPECT_EQ(tok.tokens[3], 0);
  EXPECT_NEAR(tok.reconstructed[15].x, a.states[15].x, 1e-6);
  Agent cone = a;
  cone.type = AgentType::kStatic;
  EXPECT_TRUE(tokenize_agent(vocab, cone).tokens.empty());
}

TEST(KDisks, OneTokenPerTightClusterDeterministically) {
  std::array<std::vector<MotionToken>, kNumTokenTypes> segs;
  for (int c = 0; c < 3; ++c)
    for (int i = 0; i < 50; ++i) segs[0].push_back(straight_token(2.0 + 4.0 * c + 0.001 * i));
  KDisksOptions opt;
  opt.vocab_size = 3;
  const TokenVocabulary v = build_vocabulary(segs, opt);
  ASSERT_EQ(v.size(0), 3);
  std::array<int, 3> per_cluster = {0, 0, 0};
  for (const MotionToken& t : v.tokens[0]) ++per_cluster[static_cast<int>((t.end().x - 2.0 + 1.0) / 4.0)];
  EXPECT_EQ(per_cluster, (std::array<int, 3>{1, 1, 1}));
  EXPECT_EQ(v.size(1), 0);  // no pedestrian segments, no pedestrian tokens
  const TokenVocabulary again = build_vocabulary(segs, opt);
  for (int k = 0; k < 3; ++k) EXPECT_EQ(again.tokens[0][k].end().x, v.tokens[0][k].end().x);
}

TEST(SegmentSampler, ReservoirIsBoundedAndCountsEverything) {
  Scene s;
  s.num_steps = 101;
  for (int i = 0; i < 5; ++i) s.agents.push_back(straight_agent(101, 2.0 * i));
  KDisksOptions opt;
  opt.max_samples = 30;
  SegmentSampler sampler(opt);
  sampler.add(s);
  EXPECT_EQ(sampler.seen()[0], 5 * 20);
  EXPECT_EQ(sampler.segments()[0].size(), 30u);
  // A segment is the motion in its start frame: for agent 4, 0.8 m per step.
  Scene one;
  one.num_steps = 11;
  one.agents.push_back(straight_agent(11, 8.0));
  SegmentSampler exact(opt);
  exact.add(one);
  ASSERT_EQ(exact.segments()[0].size(), 2u);
  EXPECT_NEAR(exact.segments()[0][1].poses[2].x, 2.4, 1e-5);
}

TEST(Vocabulary, SaveLoadRoundTripAndErrors) {
  TokenVocabulary vocab;
  vocab.tokens[0] = {straight_token(1.0), straight_token(3.5)};
  vocab.tokens[2] = {straight_token(0.5)};
  vocab.finalize();
  const std::string path = ::testing::TempDir() + "/awm_tokens_test.h5";
  save_vocabulary(path, vocab);
  const TokenVocabulary back = load_vocabulary(path);
  ASSERT_EQ(back.size(0), 2);
  EXPECT_EQ(back.size(1), 0);
  ASSERT_EQ(back.size(2), 1);
  EXPECT_FLOAT_EQ(static_cast<float>(back.tokens[0][1].poses[4].x), 3.5f);
  EXPECT_EQ(back.nearest(0, Pose2(), Pose2(3.4, 0, 0)), 1);
  EXPECT_EQ(back.box[0], vocab.box[0]);

  auto message = [](const std::string& p) {
    try {
      load_vocabulary(p);
    } catch (const TokenError& e) {
      return std::string(e.what());
    }
    return std::string("no error");
  };
  EXPECT_NE(message(path + ".missing").find(path + ".missing"), std::string::npos);
  const std::string junk = ::testing::TempDir() + "/awm_tokens_junk.h5";
  std::ofstream(junk) << "junk";
  EXPECT_NE(message(junk).find("not an HDF5 file"), std::string::npos);
  // A scene file is HDF5 but not a vocabulary.
  hid_t f = H5Fcreate(junk.c_str(), H5F_ACC_TRUNC, H5P_DEFAULT, H5P_DEFAULT);
  H5Fclose(f);
  EXPECT_NE(message(junk).find("not a token vocabulary"), std::string::npos);
  std::remove(path.c_str());
  std::remove(junk.c_str());
}

// Corrupted and degenerate vocabulary files get an error naming the file and
// the object, before anything is copied into a fixed-size buffer.
TEST(Vocabulary, CorruptOrDegenerateFilesAreRefused) {
  TokenVocabulary vocab;
  vocab.tokens[0] = {straight_token(1.0), straight_token(3.5)};
  vocab.finalize();
  const std::string path = ::testing::TempDir() + "/awm_tokens_corrupt.h5";
  auto message = [&]() {
    try {
      load_vocabulary(path);
    } catch (const TokenError& e) {
      return std::string(e.what());
    }
    return std::string("no error");
  };
  auto rewrite_attr = [&](const char* object, const char* name, hid_t type, hsize_t n, const void* data) {
    hid_t f = H5Fopen(path.c_str(), H5F_ACC_RDWR, H5P_DEFAULT);
    hid_t obj = H5Oopen(f, object, H5P_DEFAULT);
    H5Adelete(obj, name);
    hid_t sp = H5Screate_simple(1, &n, nullptr);
    hid_t a = H5Acreate2(obj, name, type, sp, H5P_DEFAULT, H5P_DEFAULT);
    H5Awrite(a, type, data);
    H5Aclose(a);
    H5Sclose(sp);
    H5Oclose(obj);
    H5Fclose(f);
  };
  const double box[8] = {4.8, 2.0, 1, 1, 1, 1, 1, 1};
  save_vocabulary(path, vocab);
  rewrite_attr("/vehicle", "box_length_width", H5T_NATIVE_DOUBLE, 8, box);
  EXPECT_NE(message().find("/vehicle: attribute 'box_length_width' must hold 2 floats, found 8"), std::string::npos)
      << message();
  const int32_t versions[4] = {1, 1, 1, 1};
  save_vocabulary(path, vocab);
  rewrite_attr("/", "format_version", H5T_NATIVE_INT32, 4, versions);
  EXPECT_NE(message().find("attribute 'format_version' must hold 1 integer, found 4"), std::string::npos) << message();
  EXPECT_NE(message().find(path), std::string::npos);

  TokenVocabulary one = vocab;
  one.tokens[0].pop_back();
  EXPECT_THROW(save_vocabulary(path, one), TokenError);
  TokenVocabulary same = vocab;
  same.tokens[0][1] = same.tokens[0][0];
  try {
    save_vocabulary(path, same);
    ADD_FAILURE() << "identical tokens were written";
  } catch (const TokenError& e) {
    EXPECT_NE(std::string(e.what()).find("vehicle tokens 0 and 1 are identical"), std::string::npos) << e.what();
  }
  TokenVocabulary far = vocab;
  far.tokens[0][1] = straight_token(1e6);
  EXPECT_THROW(save_vocabulary(path, far), TokenError);

  // An empty vehicle table, written behind the writer's back.
  save_vocabulary(path, vocab);
  {
    hid_t f = H5Fopen(path.c_str(), H5F_ACC_RDWR, H5P_DEFAULT);
    H5Ldelete(f, "vehicle", H5P_DEFAULT);
    const hsize_t dims[3] = {0, 5, 3};
    hid_t sp = H5Screate_simple(3, dims, nullptr);
    hid_t d = H5Dcreate2(f, "vehicle", H5T_IEEE_F32LE, sp, H5P_DEFAULT, H5P_DEFAULT, H5P_DEFAULT);
    H5Dclose(d);
    H5Sclose(sp);
    H5Fclose(f);
  }
  EXPECT_NE(message().find("the vehicle vocabulary has 0 tokens; it needs at least 2"), std::string::npos)
      << message();
  std::remove(path.c_str());
}

TEST(Tokenizer, ReconstructionOnGeneratedScenesIsAccurate) {
  const std::vector<Scene> scenes = testing::generated_scenes(27, 3);
  KDisksOptions opt;
  opt.vocab_size = 256;
  SegmentSampler sampler(opt);
  for (const Scene& s : scenes) sampler.add(s);
  const TokenVocabulary vocab = build_vocabulary(sampler.segments(), opt);
  EXPECT_EQ(vocab.size(0), 256);
  const ReconstructionError err = reconstruction_error(vocab, scenes);
  EXPECT_GT(err.tokens[0], 1000);
  EXPECT_GT(err.agents[0], 50);
  EXPECT_LT(err.corner[0], 0.25);  // `awm tokenize` reports ~0.16 m at 256 on quickstart
  EXPECT_LT(err.fde[0], 0.5);
  EXPECT_GT(err.corner[0], 0.0);
}

TEST(Tokenizer, NoisedTokensAreDrawnFromTheKNearestAndSteerBackToTheLog) {
  // Tokens of 3, 4, ..., 7 m along x; the log moves 5 m per token. With
  // top_k = 3 every token is one of the three nearest from the pose the
  // drawn tokens reached, so an agent 1 m behind the log can draw 6 m (back)
  // but never 3 m, and the reconstruction stays within 2 m of the log.
  TokenVocabulary vocab;
  for (double d : {3.0, 4.0, 5.0, 6.0, 7.0}) vocab.tokens[0].push_back(straight_token(d));
  vocab.finalize();
  const Agent a = straight_agent(201, 10.0);
  EXPECT_EQ(tokenize_agent(vocab, a, 0, {1, 9}).tokens, tokenize_agent(vocab, a).tokens);  // top_k 1: no noise
  EXPECT_EQ(tokenize_agent(vocab, a).targets, tokenize_agent(vocab, a).tokens);
  const TokenizedAgent tok = tokenize_agent(vocab, a, 0, {3, 9});
  int off_log = 0;
  for (size_t t = 0; t < tok.tokens.size(); ++t) {
    const int s0 = int(t) * kStepsPerToken;
    const std::vector<int> near = vocab.nearest_k(0, tok.reconstructed[s0], Pose2(a.states[s0 + 5].x, 0, 0), 3);
    ASSERT_EQ(near.size(), 3u);
    EXPECT_NE(std::find(near.begin(), near.end(), tok.tokens[t]), near.end()) << t;
    EXPECT_EQ(tok.targets[t], near[0]) << "the target steers back to the log";
    const double behind = a.states[s0].x - tok.reconstructed[s0].x;
    EXPECT_LE(std::abs(behind), 2.0 + 1e-6) << t;
    off_log += std::abs(behind) > 0.5;
    // The drawn token moves the reconstruction by its own length.
    EXPECT_NEAR(tok.reconstructed[s0 + 5].x - tok.reconstructed[s0].x, 3.0 + tok.tokens[t], 1e-4);
  }
  EXPECT_GT(off_log, 0) << "the noise takes the agent off the log";
  // Deterministic in the seed, another seed draws other tokens.
  EXPECT_EQ(tokenize_agent(vocab, a, 0, {3, 9}).tokens, tok.tokens);
  EXPECT_NE(tokenize_agent(vocab, a, 0, {3, 10}).tokens, tok.tokens);
  // nearest_k: nearest first.
  EXPECT_EQ(vocab.nearest_k(0, Pose2(0, 0, 0), Pose2(5.2, 0, 0), 3), (std::vector<int>{2, 3, 1}));
}

}  // namespace
}  // namespace awm
