#include "models/checkpoint.h"

#include <filesystem>

#include <torch/serialize/input-archive.h>
#include <torch/serialize/output-archive.h>
#include <torch/utils.h>

namespace awm {

namespace {

std::string shape_of(const torch::Tensor& t) {
  std::string s = "[";
  for (int64_t i = 0; i < t.dim(); ++i) s += (i ? ", " : "") + std::to_string(t.size(i));
  return s + "]";
}

const std::pair<const char*, int TokenModelOptions::*> kIntOptions[] = {
    {"hidden", &TokenModelOptions::hidden},
    {"heads", &TokenModelOptions::heads},
    {"blocks", &TokenModelOptions::blocks},
    {"vocab_size", &TokenModelOptions::vocab_size},
    {"map_neighbours", &TokenModelOptions::map_neighbours},
    {"agent_neighbours", &TokenModelOptions::agent_neighbours},
    {"temporal_window", &TokenModelOptions::temporal_window},
};

// Layout of the parameters: 1 = per-block relative-pose MLPs (before the
// shared pair embeddings), 2 = shared pair embeddings with U_k, U_v per attention.
// 3 = the temporal pair embedding takes the time offset as a sixth input.
// 4 = each step embeds the signal ahead (signal_embedding, a fourth motion input).
constexpr int64_t kParameterLayout = 4;

torch::serialize::InputArchive open(const std::string& path) {
  if (!std::filesystem::exists(path)) throw CheckpointError("checkpoint '" + path + "' does not exist");
  torch::serialize::InputArchive archive;
  try {
    archive.load_from(path);
  } catch (const std::exception& e) {
    throw CheckpointError("checkpoint '" + path + "' is not readable: " + std::string(e.what()).substr(0, 200));
  }
  // Checkpoints without meta/layout: layout 1 if they hold the per-block MLPs.
  torch::Tensor layout;
  const int64_t found = archive.try_read("meta/layout", layout)                                   ? layout.item<int64_t>()
                        : archive.try_read("param/backbone.blocks.0.temporal.rel.0.weight", layout) ? 1
                                                                                                      : kParameterLayout;
  if (found != kParameterLayout)
    throw CheckpointError("checkpoint '" + path + "' has parameter layout " + std::to_string(found) +
                          (found == 1 ? " (per-block relative-pose MLPs, written before the shared pair embeddings)" : "") +
                          "; this awm reads layout " + std::to_string(kParameterLayout) + ": re-train it");
  return archive;
}

// Copies the stored tensors `prefix` + name into `module`'s parameters and
// buffers, all or none; each missing or misshapen entry is named.
void load_module(torch::serialize::InputArchive& archive, const std::string& path, const std::string& prefix,
                 torch::nn::Module& module) {
  std::string problems;
  std::vector<std::pair<torch::Tensor, torch::Tensor>> copies;
  auto take = [&](const std::string& key, const torch::Tensor& dst, bool buffer) {
    torch::Tensor stored;
    if (!archive.try_read(prefix + key, stored, buffer)) {
      problems += "\n  " + prefix + key + ": missing from the checkpoint";
    } else if (stored.sizes() != dst.sizes()) {
      problems += "\n  " + prefix + key + ": checkpoint " + shape_of(stored) + ", model " + shape_of(dst);
    } else {
      copies.push_back({dst, stored});
    }
  };
  for (const auto& p : module.named_parameters()) take("param/" + p.key(), p.value(), false);
  for (const auto& b : module.named_buffers()) take("buffer/" + b.key(), b.value(), true);
  if (!problems.empty())
    throw CheckpointError("checkpoint '" + path + "' does not fit this model (another size or vocabulary?):" + problems);
  torch::NoGradGuard no_grad;
  for (auto& [dst, src] : copies) dst.copy_(src);
}

}  // namespace

void save_checkpoint(const std::string& path, TokenModel& model, torch::optim::Optimizer* optimizer, int64_t step,
                     const CheckpointExtras* extras) {
  torch::serialize::OutputArchive archive;
  const TokenModelOptions& o = model->options();
  for (const auto& [name, member] : kIntOptions) archive.write(std::string("meta/") + name, torch::tensor(int64_t(o.*member)));
  archive.write("meta/map_radius", torch::tensor(o.map_radius, torch::kFloat64));
  archive.write("meta/agent_radius", torch::tensor(o.agent_radius, torch::kFloat64));
  archive.write("meta/role_embeddings", torch::tensor(int64_t(o.role_embeddings)));
  archive.write("meta/ego_history", torch::tensor(int64_t(o.ego_history)));
  archive.write("meta/ego_tokens", torch::tensor(int64_t(o.ego_tokens)));
  archive.write("meta/step", torch::tensor(step));
  archive.write("meta/layout", torch::tensor(kParameterLayout));
  for (const auto& p : model->named_parameters()) archive.write("param/" + p.key(), p.value().detach());
  for (const auto& b : model->named_buffers()) archive.write("buffer/" + b.key(), b.value(), /*is_buffer=*/true);
  if (optimizer) {
    torch::serialize::OutputArchive opt;
    optimizer->save(opt);
    archive.write("optimizer", opt);
  }
  if (extras) {
    for (const auto& [name, module] : extras->modules) {
      for (const auto& p : module->named_parameters())
        archive.write("module/" + name + "/param/" + p.key(), p.value().detach());
      for (const auto& b : module->named_buffers())
        archive.write("module/" + name + "/buffer/" + b.key(), b.value(), /*is_buffer=*/true);
    }
    for (const auto& [name, opt] : extras->optimizers) {
      torch::serialize::OutputArchive a;
      opt->save(a);
      archive.write("optimizer/" + name, a);
    }
    for (const auto& [name, text] : extras->text)
      archive.write("text/" + name, torch::from_blob(const_cast<char*>(text.data()), {int64_t(text.size())}, torch::kUInt8).clone());
  }
  std::filesystem::create_directories(std::filesystem::path(path).parent_path().empty()
                                          ? std::filesystem::path(".")
                                          : std::filesystem::path(path).parent_path());
  const std::string tmp = path + ".tmp";
  archive.save_to(tmp);
  std::filesystem::rename(tmp, path);
}

TokenModelOptions read_checkpoint_options(const std::string& path) {
  torch::serialize::InputArchive archive = open(path);
  TokenModelOptions o;
  torch::Tensor t;
  for (const auto& [name, member] : kIntOptions) {
    if (!archive.try_read(std::string("meta/") + name, t))
      throw CheckpointError("checkpoint '" + path + "' has no 'meta/" + name + "': not an awm token-model checkpoint");
    o.*member = static_cast<int>(t.item<int64_t>());
  }
  if (archive.try_read("meta/map_radius", t)) o.map_radius = t.item<double>();
  if (archive.try_read("meta/agent_radius", t)) o.agent_radius = t.item<double>();
  if (archive.try_read("meta/role_embeddings", t)) o.role_embeddings = t.item<int64_t>() != 0;
  if (archive.try_read("meta/ego_history", t)) o.ego_history = t.item<int64_t>() != 0;
  if (archive.try_read("meta/ego_tokens", t)) o.ego_tokens = t.item<int64_t>() != 0;
  return o;
}

int64_t load_checkpoint(const std::string& path, TokenModel& model, torch::optim::Optimizer* optimizer) {
  torch::serialize::InputArchive archive = open(path);
  load_module(archive, path, "", *model);
  if (optimizer) {
    torch::serialize::InputArchive opt;
    if (!archive.try_read("optimizer", opt)) throw CheckpointError("checkpoint '" + path + "' has no optimiser state to resume");
    optimizer->load(opt);
  }
  torch::Tensor step;
  return archive.try_read("meta/step", step) ? step.item<int64_t>() : 0;
}

void load_checkpoint_extras(const std::string& path, CheckpointExtras* extras) {
  torch::serialize::InputArchive archive = open(path);
  for (auto& [name, module] : extras->modules) load_module(archive, path, "module/" + name + "/", *module);
  for (auto& [name, opt] : extras->optimizers) {
    torch::serialize::InputArchive a;
    if (!archive.try_read("optimizer/" + name, a))
      throw CheckpointError("checkpoint '" + path + "' has no optimiser state 'optimizer/" + name + "' to resume");
    opt->load(a);
  }
  for (auto& [name, text] : extras->text) {
    torch::Tensor t;
    if (!archive.try_read("text/" + name, t)) throw CheckpointError("checkpoint '" + path + "' has no 'text/" + name + "'");
    t = t.to(torch::kUInt8).contiguous();
    text.assign(reinterpret_cast<const char*>(t.data_ptr<uint8_t>()), size_t(t.numel()));
  }
}

TokenModel load_token_model(const std::string& path) {
  TokenModel model(read_checkpoint_options(path));
  load_checkpoint(path, model);
  return model;
}

TokenModel clone_model(const TokenModel& model) {
  TokenModel copy(model->options());
  copy_model_state(model, copy);
  return copy;
}

void copy_model_state(const TokenModel& from, TokenModel& to) {
  torch::NoGradGuard no_grad;
  const auto params = from->named_parameters();
  for (auto& p : to->named_parameters()) p.value().copy_(params[p.key()]);
  const auto buffers = from->named_buffers();
  for (auto& b : to->named_buffers()) b.value().copy_(buffers[b.key()]);
}

}  // namespace awm
