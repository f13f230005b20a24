// End-to-end tests of the `awm` executable on the smoke config.
#include <gtest/gtest.h>

#include <sys/stat.h>
#include <sys/wait.h>

#include <cstdio>
#include <filesystem>
#include <fstream>
#include <iterator>
#include <regex>
#include <string>

namespace {

namespace fs = std::filesystem;

struct Result {
  int code;
  std::string output;
};

Result run(const std::string& args) {
  const std::string cmd = std::string(AWM_CLI_PATH) + " " + args + " 2>&1";
  Result r{-1, ""};
  FILE* pipe = popen(cmd.c_str(), "r");
  if (!pipe) return r;
  char buf[4096];
  size_t n;
  while ((n = fread(buf, 1, sizeof buf, pipe)) > 0) r.output.append(buf, n);
  const int status = pclose(pipe);
  r.code = WIFEXITED(status) ? WEXITSTATUS(status) : -1;
  return r;
}

std::string slurp(const fs::path& p) {
  std::ifstream in(p, std::ios::binary);
  return {std::istreambuf_iterator<char>(in), std::istreambuf_iterator<char>()};
}

class Cli : public ::testing::Test {
 protected:
  void SetUp() override {
    dir_ = fs::path(::testing::TempDir()) / ("awm_cli_" + std::to_string(::getpid()));
    fs::create_directories(dir_);
  }
  void TearDown() override { fs::remove_all(dir_); }
  std::string smoke() const { return std::string("--config ") + AWM_SOURCE_DIR + "/configs/smoke.yaml"; }
  fs::path dir_;
};

TEST_F(Cli, GenerateSmokeSuiteEndToEnd) {
  const std::string out = (dir_ / "data").string(), runs = (dir_ / "runs").string();
  const Result r = run("generate " + smoke() + " --set generate.output_dir=" + out + " --set run.root=" + runs);
  ASSERT_EQ(r.code, 0) << r.output;
  for (const char* split : {"train", "val14", "test14-random", "test14-hard-pool", "interplan"})
    EXPECT_TRUE(fs::exists(fs::path(out) / (std::string(split) + ".h5"))) << split;
  EXPECT_NE(r.output.find("scenes/s"), std::string::npos);
  EXPECT_NE(r.output.find("dual_pedestrian_chain"), std::string::npos);
  // One experiment, one directory: runs/smoke/<stage>/ with the resolved
  // config (with the override), log and metrics.
  const fs::path experiment = fs::path(runs) / "smoke";
  const std::string config = slurp(experiment / "generate" / "config.yaml");
  EXPECT_NE(config.find("output_dir: " + out), std::string::npos) << config;
  EXPECT_NE(slurp(experiment / "generate" / "log.txt").find("total:"), std::string::npos);
  EXPECT_NE(slurp(experiment / "generate" / "metrics.jsonl").find("\"event\": \"generate_split\""), std::string::npos);

  const Result info = run("dataset info " + (fs::path(out) / "val14.h5").string());
  ASSERT_EQ(info.code, 0) << info.output;
  EXPECT_NE(info.output.find("val14"), std::string::npos) << info.output;
  EXPECT_NE(info.output.find("stopping_with_lead"), std::string::npos) << info.output;

  // The token vocabulary from the generated train split, checked on val14.
  const Result tok = run("tokenize " + smoke() + " --set generate.output_dir=" + out + " --set run.root=" + runs +
                         " --set tokens.vocab_size=64");
  ASSERT_EQ(tok.code, 0) << tok.output;
  EXPECT_TRUE(fs::exists(fs::path(out) / "tokens.h5"));
  EXPECT_NE(tok.output.find("FDE 8s"), std::string::npos) << tok.output;
  EXPECT_NE(slurp(experiment / "tokenize" / "metrics.jsonl").find("\"event\": \"tokenize\""), std::string::npos);

  // Closed-loop evaluation of a rule-based planner, reactive agents.
  const Result ev = run("eval " + smoke() + " --set generate.output_dir=" + out + " --set run.root=" + runs +
                        " --set eval.planner=idm --set eval.mode=r --set eval.split=test14-random --set eval.save_runs=true");
  ASSERT_EQ(ev.code, 0) << ev.output;
  EXPECT_NE(ev.output.find("real time"), std::string::npos) << ev.output;
  const fs::path eval_dir = experiment / "eval";
  EXPECT_TRUE(fs::exists(eval_dir / "eval_test14-random_r_idm.csv"));
  EXPECT_NE(slurp(eval_dir / "eval_test14-random_r_idm.csv").find("seed,scenario_type,score"), std::string::npos);
  const Result saved = run("dataset info " + (eval_dir / "runs_test14-random_r_idm.h5").string());
  ASSERT_EQ(saved.code, 0) << saved.output;
  EXPECT_TRUE(std::regex_search(saved.output, std::regex("scenes +14\n"))) << saved.output;
  const Result bad = run("eval " + smoke() + " --set generate.output_dir=" + out + " --set eval.planner=pdm");
  EXPECT_NE(bad.code, 0);
  EXPECT_NE(bad.output.find("eval.planner: unknown planner 'pdm' (valid: log-replay, idm, pdm-closed, ckpt:PATH, ts:PATH, tokens:idm, tokens:constant-velocity)"),
            std::string::npos)
      << bad.output;

  // test14-hard: the pool scenario PDM-Closed scores worst on, per type.
  const Result sel = run("select-hard " + smoke() + " --set generate.output_dir=" + out + " --set run.root=" + runs +
                         " --set select_hard.per_type=1");
  ASSERT_EQ(sel.code, 0) << sel.output;
  const Result hard = run("dataset info " + (fs::path(out) / "test14-hard.h5").string());
  ASSERT_EQ(hard.code, 0) << hard.output;
  EXPECT_TRUE(std::regex_search(hard.output, std::regex("scenes +14\n"))) << hard.output;
  EXPECT_TRUE(std::regex_search(hard.output, std::regex("\ntest14-hard +14 "))) << hard.output;

  // Next-token pretraining of the world model: stopped after 2 of the 4
  // steps, then resumed.
  const std::string pt = smoke() + " --set generate.output_dir=" + out + " --set run.root=" + runs;
  const fs::path run_dir = experiment / "world";
  const Result pre = run("pretrain " + pt + " --set pretrain.steps=2");
  ASSERT_EQ(pre.code, 0) << pre.output;
  EXPECT_TRUE(fs::exists(run_dir / "checkpoint.pt"));
  const Result more = run("pretrain " + pt + " --resume");
  ASSERT_EQ(more.code, 0) << more.output;
  EXPECT_NE(more.output.find("at step 2"), std::string::npos) << more.output;
  EXPECT_NE(more.output.find("top-5"), std::string::npos) << more.output;
  EXPECT_NE(slurp(run_dir / "metrics.jsonl").find("\"event\": \"val\""), std::string::npos);
  // Export the checkpoint and drive the closed loop with it as a planner.
  const Result exp = run("export --checkpoint " + (run_dir / "checkpoint.pt").string() + " --out " +
                         (dir_ / "policy.pt").string());
  ASSERT_EQ(exp.code, 0) << exp.output;
  EXPECT_TRUE(fs::exists(dir_ / "policy.pt"));
  const Result learned = run("eval " + pt + " --set eval.planner=ckpt:" + (run_dir / "checkpoint.pt").string() +
                             " --set eval.world_model=" + (run_dir / "checkpoint.pt").string() +
                             " --set eval.replan_interval=50 --set eval.max_scenes=1 --set eval.split=test14-random");
  ASSERT_EQ(learned.code, 0) << learned.output;
  EXPECT_NE(learned.output.find("1 scenarios in"), std::string::npos) << learned.output;
  // The exported file as the planner gives the same closed loop.
  const Result scripted = run("eval " + pt + " --set eval.planner=ts:" + (dir_ / "policy.pt").string() +
                              " --set eval.world_model=" + (run_dir / "checkpoint.pt").string() +
                              " --set eval.replan_interval=50 --set eval.max_scenes=1 --set eval.split=test14-random");
  ASSERT_EQ(scripted.code, 0) << scripted.output;
  const auto table = [](const std::string& out) { return out.substr(out.find("scenario type"), out.find(" scenarios in") - out.find("scenario type")); };
  const std::string native_table = table(learned.output), scripted_table = table(scripted.output);
  EXPECT_EQ(native_table.substr(0, native_table.find("\nckpt:")), scripted_table.substr(0, scripted_table.find("\nts:")));
  // The smoothing weight is part of the CSV's name, so two weights keep two files.
  for (const char* w : {"0.3", "1"}) {
    const Result smoothed = run("eval " + pt + " --set eval.planner=ckpt:" + (run_dir / "checkpoint.pt").string() +
                                " --set eval.replan_interval=50 --set eval.max_scenes=1 --set eval.split=test14-random" +
                                " --set eval.plan_smoothing=" + w);
    ASSERT_EQ(smoothed.code, 0) << smoothed.output;
    bool found = false;
    for (const auto& f : fs::directory_iterator(fs::path(runs) / "smoke" / "eval"))
      found |= f.path().filename().string().find(std::string("_smoothed") + w + ".csv") != std::string::npos;
    EXPECT_TRUE(found) << w;
  }
  // The world model hosting the other agents around a rule planner, and a
  // missing host checkpoint named.
  const Result hosted = run("eval " + pt + " --set eval.planner=idm --set eval.mode=host --set eval.host_model=" +
                            (run_dir / "checkpoint.pt").string() + " --set eval.max_scenes=2 --set eval.split=test14-random");
  ASSERT_EQ(hosted.code, 0) << hosted.output;
  EXPECT_NE(hosted.output.find("hosting the world model"), std::string::npos) << hosted.output;
  EXPECT_NE(hosted.output.find("2 scenarios in"), std::string::npos) << hosted.output;
  const Result filtered_host = run("eval " + pt + " --set eval.planner=idm --set eval.mode=host --set eval.host_model=" +
                                   (run_dir / "checkpoint.pt").string() + " --set eval.host_filter.keep_on_road=true" +
                                   " --set eval.max_scenes=1 --set eval.split=test14-random");
  ASSERT_EQ(filtered_host.code, 0) << filtered_host.output;
  EXPECT_NE(filtered_host.output.find("(greedy, filtered: road)"), std::string::npos) << filtered_host.output;
  // The world model's open-loop table, no path given (the experiment's
  // world/), with the filtered world model as a second row.
  const Result world = run("eval-world " + pt + " --set eval_world.scenes=2 --set eval_world.samples=2" +
                           " --set eval_world.filter.keep_on_road=true --set eval_world.filter.avoid_contact=true");
  ASSERT_EQ(world.code, 0) << world.output;
  for (const char* row : {"world model, top-5 x 2", "filtered (road + contact)", "constant velocity", "log, replayed as tokens",
                          "log, even vs odd scenes"})
    EXPECT_NE(world.output.find(row), std::string::npos) << row << "\n" << world.output;
  // The filter acts: the filtered row's figures are not the plain row's again.
  const auto row_of = [&](const std::string& name) {
    const size_t at = world.output.find(name);
    if (at == std::string::npos) return std::string("missing");
    const size_t figures = world.output.find_first_not_of(' ', at + name.size());
    return world.output.substr(figures, world.output.find('\n', at) - figures);
  };
  EXPECT_NE(row_of("world model, top-5 x 2"), row_of("  filtered (road + contact)")) << world.output;
  const std::string world_metrics = slurp(experiment / "eval-world" / "metrics.jsonl");
  for (const char* event : {"\"event\": \"world_model\"", "\"event\": \"world_model_filtered\"", "\"event\": \"logged\"",
                            "\"event\": \"realism_world_model_filtered\""})
    EXPECT_NE(world_metrics.find(event), std::string::npos) << event << "\n" << world_metrics;
  const Result bad_world = run("eval-world " + pt + " --set eval_world.world_model=" + (dir_ / "none.pt").string());
  EXPECT_NE(bad_world.code, 0);
  EXPECT_NE(bad_world.output.find("eval_world.world_model"), std::string::npos) << bad_world.output;
  const Result bad_margin = run("eval-world " + pt + " --set eval_world.filter.offroad_margin=-1");
  EXPECT_NE(bad_margin.code, 0);
  EXPECT_NE(bad_margin.output.find("eval_world.filter.offroad_margin must be in [0, 5] m, got -1"), std::string::npos)
      << bad_margin.output;
  const Result bad_host = run("eval " + pt + " --set eval.planner=idm --set eval.mode=host --set eval.host_model=" +
                              (dir_ / "none.pt").string());
  EXPECT_NE(bad_host.code, 0);
  EXPECT_NE(bad_host.output.find("eval.host_model"), std::string::npos) << bad_host.output;
  // The planner of the experiment starts from its world model, no path
  // given; GRPO fine-tunes it against that world model: one iteration,
  // then resumed to two.
  const std::string ckpt = (run_dir / "checkpoint.pt").string();
  const Result planner = run("pretrain " + pt + " --set pretrain.target=planner --set pretrain.steps=1");
  ASSERT_EQ(planner.code, 0) << planner.output;
  EXPECT_NE(planner.output.find("planner initialised from " + ckpt), std::string::npos) << planner.output;
  const fs::path planner_ckpt = experiment / "planner" / "checkpoint.pt";
  EXPECT_TRUE(fs::exists(planner_ckpt));
  // DAgger: the planner drives two training scenes, IDM drives on from its
  // states, one step on logs and branches; resumed, it reuses the branches.
  const std::string dg = pt + " --set eval.replan_interval=25 --set dagger.scenes=2 --set dagger.steps=1";
  // The smoke planner leaves the road, and IDM cannot bring it back: with
  // safe labels no branch is left, and the error says which key dropped them.
  const Result unsafe = run("dagger " + dg + " --set dagger.branch_every=50");
  EXPECT_NE(unsafe.code, 0);
  EXPECT_NE(unsafe.output.find("dagger.safe_labels drops them"), std::string::npos) << unsafe.output;
  const Result dagger = run("dagger " + dg + " --set dagger.branch_every=50 --set dagger.safe_labels=false");
  ASSERT_EQ(dagger.code, 0) << dagger.output;
  EXPECT_TRUE(std::regex_search(dagger.output, std::regex("\\n[0-9]+ branches in .*relabelled.h5"))) << dagger.output;
  EXPECT_NE(dagger.output.find("idm, from the branch points"), std::string::npos) << dagger.output;
  EXPECT_TRUE(fs::exists(experiment / "dagger" / "checkpoint.pt"));
  const Result dagger_more = run("dagger " + dg + " --set dagger.safe_labels=false --resume");
  ASSERT_EQ(dagger_more.code, 0) << dagger_more.output;
  EXPECT_NE(dagger_more.output.find("resumed with the"), std::string::npos) << dagger_more.output;
  const Result bad_branch = run("dagger " + dg + " --set dagger.branch_every=7");
  EXPECT_NE(bad_branch.code, 0);
  EXPECT_NE(bad_branch.output.find("dagger.branch_every must be a multiple of 5"), std::string::npos) << bad_branch.output;
  const Result learned_expert = run("dagger " + dg + " --set dagger.expert=ckpt:" + ckpt);
  EXPECT_NE(learned_expert.code, 0);
  EXPECT_NE(learned_expert.output.find("dagger.expert"), std::string::npos) << learned_expert.output;
  const std::string ft = pt + " --set eval.replan_interval=25";
  const Result tune = run("finetune " + ft + " --set finetune.iterations=1");
  ASSERT_EQ(tune.code, 0) << tune.output;
  const fs::path ft_dir = experiment / "grpo";
  EXPECT_TRUE(fs::exists(ft_dir / "checkpoint.pt"));
  EXPECT_TRUE(fs::exists(ft_dir / "best.pt"));
  EXPECT_NE(slurp(ft_dir / "config.yaml").find("planner: " + planner_ckpt.string()), std::string::npos)
      << "the resolved inputs are saved with the run";
  EXPECT_NE(tune.output.find("pretrained planner"), std::string::npos) << tune.output;
  EXPECT_NE(tune.output.find("rollouts (scene x sample) per second"), std::string::npos) << tune.output;
  const Result tune_more = run("finetune " + ft + " --resume");
  ASSERT_EQ(tune_more.code, 0) << tune_more.output;
  EXPECT_NE(tune_more.output.find("at iteration 1"), std::string::npos) << tune_more.output;
  const std::string ft_metrics = slurp(ft_dir / "metrics.jsonl");
  EXPECT_NE(ft_metrics.find("\"event\": \"train\", \"iteration\": 2"), std::string::npos) << ft_metrics;
  EXPECT_NE(ft_metrics.find("\"clip_fraction\""), std::string::npos);
  // The fine-tuned checkpoint is a planner like any other.
  const Result tuned_eval = run("eval " + pt + " --set eval.planner=ckpt:" + (ft_dir / "best.pt").string() +
                                " --set eval.replan_interval=50 --set eval.max_scenes=1 --set eval.split=test14-random");
  ASSERT_EQ(tuned_eval.code, 0) << tuned_eval.output;
  // GRPO whose rollouts are closed-loop runs (another experiment, inputs named).
  const std::string named_inputs = " --set finetune.planner=" + planner_ckpt.string() + " --set finetune.world_model=" + ckpt;
  const Result closed = run("finetune " + pt + " --set run.name=closed --set eval.replan_interval=5" + named_inputs +
                            " --set finetune.rollouts=closed_loop --set finetune.iterations=1 --set finetune.decisions=2");
  ASSERT_EQ(closed.code, 0) << closed.output;
  EXPECT_NE(slurp(fs::path(runs) / "closed" / "grpo" / "metrics.jsonl").find("\"event\": \"train\", \"iteration\": 1"),
            std::string::npos);
  const Result off_boundary = run("finetune " + pt + " --set run.name=closed2 --set eval.replan_interval=3" + named_inputs +
                                  " --set finetune.rollouts=closed_loop --set finetune.iterations=1");
  EXPECT_NE(off_boundary.code, 0);
  EXPECT_NE(off_boundary.output.find("eval.replan_interval must be a multiple of 5"), std::string::npos) << off_boundary.output;
  const Result bad_group = run("finetune " + ft + " --set finetune.group_size=1");
  EXPECT_NE(bad_group.code, 0);
  EXPECT_NE(bad_group.output.find("finetune.group_size must be >= 2, got 1"), std::string::npos) << bad_group.output;
  // An experiment without the stage a default input comes from names the
  // command that makes it; an explicit path still overrides.
  const Result no_world = run("finetune " + pt + " --set run.name=fresh --set finetune.planner=" + ckpt);
  EXPECT_NE(no_world.code, 0);
  EXPECT_NE(no_world.output.find("finetune.world_model: the experiment 'fresh' has no world stage yet"), std::string::npos)
      << no_world.output;
  EXPECT_NE(no_world.output.find("run `awm pretrain --set run.name=fresh` first"), std::string::npos) << no_world.output;
  const Result no_planner = run("finetune " + pt + " --set run.name=fresh --set finetune.world_model=" + ckpt);
  EXPECT_NE(no_planner.output.find("awm pretrain --set pretrain.target=planner"), std::string::npos) << no_planner.output;
  const Result orphan = run("pretrain " + pt + " --set run.name=fresh --set pretrain.target=planner");
  EXPECT_NE(orphan.code, 0);
  EXPECT_NE(orphan.output.find("pretrain.init: the experiment 'fresh' has no world stage yet"), std::string::npos)
      << orphan.output;
  const Result clobber = run("finetune " + pt + " --set finetune.planner=" + (ft_dir / "best.pt").string());
  EXPECT_NE(clobber.code, 0);
  EXPECT_NE(clobber.output.find("is where this run writes its checkpoints"), std::string::npos) << clobber.output;
  // The AWM's coalition search against the experiment's reference planner.
  const Result probe = run("probe " + pt + " --set probe.max_scenes=3 --set probe.coalition.horizon_tokens=6");
  ASSERT_EQ(probe.code, 0) << probe.output;
  EXPECT_NE(probe.output.find("attacked"), std::string::npos) << probe.output;
  EXPECT_NE(slurp(experiment / "probe" / "coalitions_val14.csv").find("seed,scenario_type,pool,primary"), std::string::npos);
  const Result untrained = run("probe " + pt + " --set probe.coalition.selector=learned");
  EXPECT_NE(untrained.code, 0);
  EXPECT_NE(untrained.output.find("run awm stage-a"), std::string::npos) << untrained.output;
  // Stage A on the experiment's world model and GRPO planner, no path given;
  // resumed; its bundle gives probe the learned coalition search.
  const Result stage_a = run("stage-a " + pt + " --set stage_a.iterations=1 --set stage_a.calibrator_iterations=0");
  ASSERT_EQ(stage_a.code, 0) << stage_a.output;
  EXPECT_NE(stage_a.output.find("U normal"), std::string::npos) << stage_a.output;
  EXPECT_NE(stage_a.output.find("a Stage I iteration's cost (mean of 1): coalitions"), std::string::npos) << stage_a.output;
  const fs::path sa_dir = experiment / "stage-a";
  EXPECT_TRUE(fs::exists(sa_dir / "awm.pt"));
  EXPECT_NE(slurp(sa_dir / "config.yaml").find("planner: " + (ft_dir / "best.pt").string()), std::string::npos);
  const Result stage_a_more = run("stage-a " + pt + " --resume");
  ASSERT_EQ(stage_a_more.code, 0) << stage_a_more.output;
  EXPECT_NE(stage_a_more.output.find("at step 1 of 3"), std::string::npos) << stage_a_more.output;
  const std::string sa_metrics = slurp(sa_dir / "metrics.jsonl");
  EXPECT_NE(sa_metrics.find("\"event\": \"train\", \"iteration\": 2"), std::string::npos) << sa_metrics;
  EXPECT_NE(sa_metrics.find("\"event\": \"calibrate\", \"iteration\": 1"), std::string::npos) << sa_metrics;
  const Result learned_probe = run("probe " + pt + " --set probe.max_scenes=3 --set probe.coalition.selector=learned" +
                                   " --set probe.coalition.pair_ranker=true --set probe.coalition.coalition=adaptive" +
                                   " --set probe.coalition.horizon_tokens=6 --set probe.samples=1 --set probe.save_worst=2");
  ASSERT_EQ(learned_probe.code, 0) << learned_probe.output;
  EXPECT_NE(learned_probe.output.find((sa_dir / "awm.pt").string()), std::string::npos) << learned_probe.output;
  EXPECT_NE(learned_probe.output.find("utility U over 3 scenes x 1 samples"), std::string::npos) << learned_probe.output;
  EXPECT_NE(slurp(experiment / "probe" / "branches_val14.csv").find("seed,scenario_type,primary,partner,p_pair"),
            std::string::npos);
  EXPECT_NE(learned_probe.output.find("scenes the AWM hurts most"), std::string::npos) << learned_probe.output;
  EXPECT_NE(learned_probe.output.find("attackers against their logs: ADE"), std::string::npos) << learned_probe.output;
  EXPECT_NE(slurp(experiment / "probe" / "metrics.jsonl").find("\"gain_oracle\": "), std::string::npos);
  EXPECT_TRUE(fs::exists(experiment / "probe" / "branches_val14.h5"));
  const Result branches_info = run("dataset info " + (experiment / "probe" / "branches_val14.h5").string());
  EXPECT_EQ(branches_info.code, 0) << branches_info.output;
  const Result exported_awm = run("export --checkpoint " + (sa_dir / "awm.pt").string() + " --out " + (dir_ / "awm_host.pt").string());
  ASSERT_EQ(exported_awm.code, 0) << exported_awm.output;
  EXPECT_NE(exported_awm.output.find("an AWM bundle"), std::string::npos) << exported_awm.output;
  // Every ablation switch of Stage A runs end to end.
  const std::string inputs = " --set stage_a.world_model=" + ckpt + " --set stage_a.planner=" + (ft_dir / "best.pt").string() +
                             " --set stage_a.iterations=1 --set stage_a.calibrator_iterations=1";
  // Runs `command` once per switch, each under its own run.name: the
  // stage's `file` exists and its config.yaml records the switch.
  int ablation = 0;
  auto each_switch = [&](const std::string& command, const std::string& stage, const std::string& inputs,
                         const std::vector<std::string>& switches, const char* file) {
    std::vector<Result> results;
    for (const std::string& sw : switches) {
      const std::string name = "ablate-" + std::to_string(ablation++);
      results.push_back(run(command + " " + pt + " --set run.name=" + name + inputs + " --set " + sw));
      const Result& r = results.back();
      EXPECT_EQ(r.code, 0) << sw << "\n" << r.output;
      EXPECT_TRUE(fs::exists(fs::path(runs) / name / stage / file)) << sw;
      const std::string value = sw.substr(sw.rfind('.') + 1);
      EXPECT_NE(slurp(fs::path(runs) / name / stage / "config.yaml").find(value.substr(0, value.find('=')) + ": " +
                                                                          value.substr(value.find('=') + 1)),
                std::string::npos)
          << sw;
    }
    return results;
  };
  const std::vector<std::string> switches = {"stage_a.credit=broadcast", "stage_a.credit=assignment",
                                             "stage_a.coalition.selector=heuristic", "stage_a.coalition.pair_ranker=false",
                                             "stage_a.coalition.coalition=k1", "stage_a.coalition.coalition=k2",
                                             "stage_a.coalition.proposal.budget=2"};
  const std::vector<Result> a_runs = each_switch("stage-a", "stage-a", inputs, switches, "awm.pt");
  for (size_t i = 0; i < switches.size(); ++i)
    if (switches[i].find("coalition=k") != std::string::npos) {
      EXPECT_NE(a_runs[i].output.find("Stage II is skipped"), std::string::npos) << switches[i] << "\n" << a_runs[i].output;
    }
  // Stage B on the experiment's GRPO planner, AWM and world model, no path
  // given; resumed; its best.pt is a planner like any other.
  const Result stage_b = run("stage-b " + pt + " --set stage_b.iterations=1");
  ASSERT_EQ(stage_b.code, 0) << stage_b.output;
  EXPECT_NE(stage_b.output.find("Tail-CVaR"), std::string::npos) << stage_b.output;
  EXPECT_NE(stage_b.output.find("reference planner (the start)"), std::string::npos) << stage_b.output;
  EXPECT_NE(stage_b.output.find("an iteration's cost (mean of 1): coalitions"), std::string::npos) << stage_b.output;
  const fs::path sb_dir = experiment / "stage-b";
  EXPECT_TRUE(fs::exists(sb_dir / "best.pt"));
  EXPECT_NE(slurp(sb_dir / "config.yaml").find("awm: " + (sa_dir / "awm.pt").string()), std::string::npos);
  EXPECT_NE(slurp(sb_dir / "validation.csv").find("iteration,score_nr,score_r,selection"), std::string::npos);
  const Result stage_b_more = run("stage-b " + pt + " --resume");
  ASSERT_EQ(stage_b_more.code, 0) << stage_b_more.output;
  EXPECT_NE(stage_b_more.output.find("at iteration 1"), std::string::npos) << stage_b_more.output;
  const std::string sb_metrics = slurp(sb_dir / "metrics.jsonl");
  EXPECT_NE(sb_metrics.find("\"event\": \"train\", \"iteration\": 2"), std::string::npos) << sb_metrics;
  EXPECT_NE(sb_metrics.find("\"lambda_collision\""), std::string::npos) << sb_metrics;
  const Result robust_eval = run("eval " + pt + " --set eval.planner=ckpt:" + (sb_dir / "best.pt").string() +
                                 " --set eval.replan_interval=50 --set eval.max_scenes=1 --set eval.split=test14-random");
  ASSERT_EQ(robust_eval.code, 0) << robust_eval.output;
  // Every ablation switch of Stage B runs end to end (no validation: the
  // run above covers it).
  const std::string b_inputs = " --set stage_b.planner=" + (ft_dir / "best.pt").string() + " --set stage_b.awm=" +
                               (sa_dir / "awm.pt").string() + " --set stage_b.world_model=" + ckpt +
                               " --set stage_b.iterations=1 --set stage_b.val_scenes=0";
  each_switch("stage-b", "stage-b", b_inputs,
              {"stage_b.objective=expected_regret", "stage_b.objective=adversarial_utility", "stage_b.tau=1",
               "stage_b.retention=false", "stage_b.duals=false", "stage_b.paradigm=planner_only",
               "stage_b.paradigm=alternating", "stage_b.paradigm=warmup_alternating", "stage_b.coalition.admission=0",
               "stage_b.reference_sampling=greedy"},
              "checkpoint.pt");
  EXPECT_FALSE(fs::exists(fs::path(runs) / ("ablate-" + std::to_string(ablation - 1)) / "stage-b" / "best.pt"));
  const Result unvalidated = run("stage-b " + pt + " --set run.name=ablate-" + std::to_string(ablation - 1) + b_inputs);
  EXPECT_NE(unvalidated.output.find("no validation (stage_b.val_scenes = 0): no best.pt"), std::string::npos)
      << unvalidated.output;
  const Result bad_tau = run("stage-b " + pt + " --set stage_b.tau=0");
  EXPECT_NE(bad_tau.code, 0);
  EXPECT_NE(bad_tau.output.find("stage_b.tau must be in (0, 1], got 0"), std::string::npos) << bad_tau.output;
  const Result bad_kappa = run("stage-b " + pt + " --set stage_b.kappa=[0.1,0.2]");
  EXPECT_NE(bad_kappa.code, 0);
  EXPECT_NE(bad_kappa.output.find("stage_b.kappa must list 6 rates"), std::string::npos) << bad_kappa.output;
  const Result no_awm = run("stage-b " + pt + " --set run.name=fresh --set stage_b.planner=" + (ft_dir / "best.pt").string());
  EXPECT_NE(no_awm.code, 0);
  EXPECT_NE(no_awm.output.find("awm stage-a"), std::string::npos) << no_awm.output;
  const Result bad_samples = run("stage-a " + pt + " --set stage_a.samples=0");
  EXPECT_NE(bad_samples.code, 0);
  EXPECT_NE(bad_samples.output.find("stage_a.samples must be >= 1, got 0"), std::string::npos) << bad_samples.output;
  const Result missing_ckpt = run("finetune " + ft + " --set finetune.world_model=" + (dir_ / "none.pt").string());
  EXPECT_NE(missing_ckpt.code, 0);
  EXPECT_NE(missing_ckpt.output.find("none.pt' does not exist"), std::string::npos) << missing_ckpt.output;

  const Result missing = run("eval " + pt + " --set eval.planner=ckpt:" + (dir_ / "nothing.pt").string());
  EXPECT_NE(missing.code, 0);
  EXPECT_NE(missing.output.find("nothing.pt' does not exist"), std::string::npos) << missing.output;
  const Result bad_model = run("pretrain " + pt + " --set model.heads=3");
  EXPECT_NE(bad_model.code, 0);
  EXPECT_NE(bad_model.output.find("model.hidden (32) must be a multiple of model.heads (3)"), std::string::npos)
      << bad_model.output;

  // Same config, same seed: byte-identical files.
  const std::string out2 = (dir_ / "data2").string();
  ASSERT_EQ(run("generate " + smoke() + " --set generate.output_dir=" + out2 + " --set run.root=" + runs +
                " --set generate.splits=[val14]").code, 0);
  EXPECT_EQ(slurp(fs::path(out) / "val14.h5"), slurp(fs::path(out2) / "val14.h5"));
}

TEST_F(Cli, ConfigPrecedenceAndResolvedOutput) {
  const Result r = run("config " + smoke() + " --set generate.num_train=5");
  ASSERT_EQ(r.code, 0) << r.output;
  EXPECT_NE(r.output.find("num_train: 5"), std::string::npos) << r.output;   // --set beats the file
  EXPECT_NE(r.output.find("seed: 7"), std::string::npos) << r.output;        // the file beats defaults
  EXPECT_NE(r.output.find("max_agents: 60"), std::string::npos) << r.output; // defaults fill the rest
  const Result embedded = run("config --config @smoke");
  EXPECT_EQ(embedded.code, 0);
  EXPECT_NE(embedded.output.find("output_dir: data/smoke"), std::string::npos);
  // Every embedded config loads (their keys are checked against the schema).
  for (const char* name : {"quickstart", "standard", "paper"}) {
    const Result e = run(std::string("config --config @") + name);
    EXPECT_EQ(e.code, 0) << name << "\n" << e.output;
    EXPECT_NE(e.output.find(std::string("output_dir: data/") + name), std::string::npos) << name;
    // Stage inputs come from the experiment directory: a config that pins
    // them sends every run.name to one experiment's files.
    for (const char* section : {"\nfinetune:\n", "\nstage_a:\n", "\nprobe:\n"}) {
      const size_t at = e.output.find(section);
      ASSERT_NE(at, std::string::npos) << section;
      const std::string head = e.output.substr(at, 80);
      EXPECT_NE(head.find("  planner: \"\"\n"), std::string::npos) << name << head;
      EXPECT_NE(head.find("  world_model: \"\"\n"), std::string::npos) << name << head;
    }
  }
}

TEST_F(Cli, ConfigErrorsNameTheProblem) {
  Result r = run("config " + smoke() + " --set generate.num_trian=5");
  EXPECT_NE(r.code, 0);
  EXPECT_NE(r.output.find("unknown key 'generate.num_trian' (did you mean 'generate.num_train'?)"), std::string::npos)
      << r.output;
  r = run("config " + smoke() + " --set generate.num_train=many");
  EXPECT_NE(r.code, 0);
  EXPECT_NE(r.output.find("key 'generate.num_train' has value 'many', expected int"), std::string::npos) << r.output;
  r = run("config --config /nonexistent/awm.yaml");
  EXPECT_NE(r.code, 0);
  EXPECT_NE(r.output.find("/nonexistent/awm.yaml"), std::string::npos) << r.output;
  const fs::path bad = dir_ / "bad.yaml";
  std::ofstream(bad) << "generate:\n  splits: [train\n";
  r = run("config --config " + bad.string());
  EXPECT_NE(r.code, 0);
  EXPECT_NE(r.output.find(bad.string()), std::string::npos) << r.output;
  r = run("generate " + smoke() + " --set generate.min_agents=0 --set run.root=" + (dir_ / "runs").string());
  EXPECT_NE(r.code, 0);
  EXPECT_NE(r.output.find("generate.min_agents"), std::string::npos) << r.output;
}

// The inputs issue 16 found crashing, hanging or silently wrong: each is now
// a clear error naming the file, key or value.
TEST_F(Cli, BadConfigInputsAreRefusedWithTheirKey) {
  auto refused = [&](const std::string& args, const std::string& part) {
    const Result r = run(args);
    EXPECT_NE(r.code, 0) << args << "\n" << r.output;
    EXPECT_NE(r.output.find(part), std::string::npos) << args << "\n" << r.output;
  };
  refused("config --config \"\"", "--config is empty");
  refused("config --config /dev/zero", "config file '/dev/zero' is not a regular file");
  const fs::path fifo = dir_ / "fifo.yaml";
  ASSERT_EQ(::mkfifo(fifo.c_str(), 0600), 0);
  refused("config --config " + fifo.string(), "is not a regular file");
  const fs::path two = dir_ / "two.yaml";
  std::ofstream(two) << "run:\n  name: a\n---\nrun:\n  name: b\n";
  refused("config --config " + two.string(), "holds 2 YAML documents");
  refused("config " + smoke() + " --set generate.duration_s=nan",
          "key 'generate.duration_s' has value 'nan', expected finite float");
  refused("config " + smoke() + " --set pretrain.lr=.inf", "key 'pretrain.lr' has value '.inf', expected finite float");
  refused("config " + smoke() + " --set pretrain.warmup_steps=-1", "pretrain.warmup_steps must be >= 0, got -1");
  refused("config " + smoke() + " --set pretrain.threads=-2", "pretrain.threads must be >= 0, got -2");
  refused("config " + smoke() + " --set probe.threads=-1", "probe.threads must be >= 0, got -1");
  refused("config " + smoke() + " --set pretrain.departure_weight=0.5", "pretrain.departure_weight must be >= 1");
  refused("config " + smoke() + " --set model.max_agents=0", "model.max_agents must be in [1, 4096], got 0");
  refused("config " + smoke() + " --set generate.output_dir=", "generate.output_dir: is empty");
  refused("config " + smoke() + " --set eval.batch_scenes=0", "eval.batch_scenes must be in [1, 4096], got 0");
  refused("config " + smoke() + " --set eval.candidates=0", "eval.candidates must be in [1, 256], got 0");
  refused("config " + smoke() + " --set eval.candidate_temperature=0", "eval.candidate_temperature must be > 0");
  refused("config " + smoke() + " --set eval.plan_tokens=0", "eval.plan_tokens must be in [1, 64], got 0");
  refused("config " + smoke() + " --set eval.departure_horizon=-1", "eval.departure_horizon must be in [0, 64], got -1");
  refused("config " + smoke() + " --set eval.accel_time_constant=-0.1", "eval.accel_time_constant must be >= 0");
  refused("config " + smoke() + " --set eval.plan_tokens=4 --set eval.stopping_check=true",
          "eval.plan_tokens: 4 tokens are shorter than the 4 s (8 tokens)");
}

// A suite without its manifest (a killed `awm generate`) is incomplete to
// every reader; outputs that would overwrite an input are refused.
TEST_F(Cli, IncompleteSuitesAndOverwritingOutputsAreRefused) {
  const std::string out = (dir_ / "data").string(), runs = (dir_ / "runs").string();
  const std::string cfg = smoke() + " --set generate.output_dir=" + out + " --set run.root=" + runs;
  Result r = run("generate " + cfg + " --set generate.splits=[train,val14]");
  ASSERT_EQ(r.code, 0) << r.output;
  EXPECT_TRUE(fs::exists(fs::path(out) / "manifest.yaml"));
  r = run("eval " + cfg + " --set eval.planner=idm --set eval.split=test14-random");
  EXPECT_NE(r.code, 0);
  EXPECT_NE(r.output.find("test14-random.h5 is not in its manifest"), std::string::npos) << r.output;
  r = run("tokenize " + cfg + " --set tokens.vocab_size=64 --set tokens.output=" + out + "/train.h5");
  EXPECT_NE(r.code, 0);
  EXPECT_NE(r.output.find("tokens.output '" + out + "/train.h5' is the scene file tokens.train_file reads"),
            std::string::npos)
      << r.output;
  r = run("tokenize " + cfg + " --set tokens.vocab_size=64");
  ASSERT_EQ(r.code, 0) << r.output;
  // Nothing to validate on: said, not "val loss 0.000".
  r = run("pretrain " + cfg + " --set pretrain.steps=1 --set pretrain.val_scenes=0 --set pretrain.open_loop_scenes=0");
  ASSERT_EQ(r.code, 0) << r.output;
  EXPECT_NE(r.output.find("no validation: pretrain.val_scenes is 0"), std::string::npos) << r.output;
  EXPECT_EQ(r.output.find("val loss"), std::string::npos) << r.output;
  // An edited split no longer matches its manifest.
  fs::copy_file(fs::path(out) / "val14.h5", dir_ / "copy.h5");
  std::ofstream(fs::path(out) / "val14.h5", std::ios::app) << "x";
  r = run("eval " + cfg + " --set eval.planner=idm");
  EXPECT_NE(r.code, 0);
  EXPECT_NE(r.output.find("val14.h5 has"), std::string::npos) << r.output;
  EXPECT_NE(r.output.find("re-run awm generate"), std::string::npos) << r.output;
  fs::remove(fs::path(out) / "manifest.yaml");
  r = run("pretrain " + cfg + " --set pretrain.steps=1");
  EXPECT_NE(r.code, 0);
  EXPECT_NE(r.output.find("incomplete: it has no manifest.yaml"), std::string::npos) << r.output;
  // A file named explicitly is read as it is.
  r = run("eval " + cfg + " --set eval.planner=idm --set eval.max_scenes=2 --set eval.file=" + (dir_ / "copy.h5").string());
  EXPECT_EQ(r.code, 0) << "an explicit file is read without the manifest: " << r.output;
  // export onto its own checkpoint.
  const fs::path ckpt = dir_ / "model.pt";
  std::ofstream(ckpt) << "x";
  r = run("export --checkpoint " + ckpt.string() + " --out " + ckpt.string());
  EXPECT_NE(r.code, 0);
  EXPECT_NE(r.output.find("is the checkpoint being exported"), std::string::npos) << r.output;
  EXPECT_EQ(slurp(ckpt), "x");
}

TEST_F(Cli, DatasetInfoOnBadFiles) {
  Result r = run("dataset info " + (dir_ / "missing.h5").string());
  EXPECT_NE(r.code, 0);
  EXPECT_NE(r.output.find("missing.h5"), std::string::npos) << r.output;
  const fs::path junk = dir_ / "junk.h5";
  std::ofstream(junk) << "not an hdf5 file";
  r = run("dataset info " + junk.string());
  EXPECT_NE(r.code, 0);
  EXPECT_NE(r.output.find("junk.h5"), std::string::npos) << r.output;
}

TEST_F(Cli, ConfigReferenceInDocsIsUpToDate) {
  const Result r = run("config --docs");
  ASSERT_EQ(r.code, 0) << r.output;
  EXPECT_EQ(r.output, slurp(fs::path(AWM_SOURCE_DIR) / "docs" / "config.md"))
      << "docs/config.md is stale: regenerate it with `awm config --docs > docs/config.md`";
}

}  // namespace
