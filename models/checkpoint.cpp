#include "models/checkpoint.h"

#include <cmath>
#include <cstring>
#include <filesystem>
#include <fstream>
#include <limits>
#include <sstream>

#include <fmt/format.h>
#include <torch/optim/adam.h>
#include <torch/optim/adamw.h>
#include <torch/serialize/input-archive.h>
#include <torch/serialize/output-archive.h>
#include <torch/utils.h>

#include "core/run_directory.h"
#include "models/model_config.h"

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
// 5 = meta/lead_input, meta/lane_input: the motion MLP also reads the lead (3
// more inputs) and the lane frame (5 more).
constexpr int64_t kParameterLayout = 5;

// The file is the torch archive (a zip) followed by a footer: magic,
// archive length, FNV-1a 64 of the archive bytes. torch's reader does not
// verify its records' CRCs, so the footer is what catches a flipped byte, a
// truncation or an emptied record before torch parses anything.
constexpr char kFooterMagic[8] = {'A', 'W', 'M', 'C', 'K', 'P', 'T', '1'};
constexpr size_t kFooterBytes = 24;
constexpr std::uintmax_t kMaxCheckpointBytes = std::uintmax_t(16) << 30;

uint64_t fnv1a64(const char* data, size_t n) {
  uint64_t h = 1469598103934665603ull;
  for (size_t i = 0; i < n; ++i) {
    h ^= static_cast<unsigned char>(data[i]);
    h *= 1099511628211ull;
  }
  return h;
}

void put_u64(std::string* out, uint64_t v) {
  for (int i = 0; i < 8; ++i) out->push_back(static_cast<char>((v >> (8 * i)) & 0xff));
}
uint64_t get_u64(const char* p) {
  uint64_t v = 0;
  for (int i = 7; i >= 0; --i) v = (v << 8) | static_cast<unsigned char>(p[i]);
  return v;
}

[[noreturn]] void fail(const std::string& path, const std::string& what) {
  throw CheckpointError("checkpoint '" + path + "' " + what);
}

// The archive bytes of `path`, its footer verified.
std::string read_verified(const std::string& path) {
  std::error_code ec;
  if (!std::filesystem::exists(path, ec)) fail(path, "does not exist");
  if (!std::filesystem::is_regular_file(path, ec)) fail(path, "is not a regular file");
  const std::uintmax_t size = std::filesystem::file_size(path, ec);
  if (ec) fail(path, "is not readable: " + ec.message());
  if (size > kMaxCheckpointBytes) fail(path, fmt::format("is {} bytes, more than a checkpoint can be", size));
  std::string bytes(static_cast<size_t>(size), '\0');
  std::ifstream in(path, std::ios::binary);
  if (!in.read(bytes.data(), static_cast<std::streamsize>(size))) fail(path, "is not readable");
  if (size < kFooterBytes || std::memcmp(bytes.data() + size - kFooterBytes, kFooterMagic, 8) != 0)
    fail(path, "has no awm integrity footer: it is truncated, or not an awm checkpoint (or one written before "
               "checkpoints carried checksums: re-train it)");
  const char* footer = bytes.data() + size - kFooterBytes;
  const uint64_t length = get_u64(footer + 8), stored = get_u64(footer + 16);
  if (length != size - kFooterBytes)
    fail(path, fmt::format("is damaged: its footer declares {} archive bytes, the file holds {}", length,
                           size - kFooterBytes));
  bytes.resize(static_cast<size_t>(length));
  const uint64_t computed = fnv1a64(bytes.data(), bytes.size());
  if (computed != stored)
    fail(path, fmt::format("fails its checksum (stored {:016x}, computed {:016x}): the file is corrupt", stored,
                           computed));
  return bytes;
}

// A tensor whose shape and strides reach past its storage would be read out
// of bounds by the first copy.
void check_tensor_storage(const std::string& path, const std::string& key, const torch::Tensor& t) {
  if (!t.defined()) return;
  if (t.layout() != torch::kStrided) fail(path, "entry '" + key + "' is not a dense tensor");
  int64_t last = t.storage_offset();
  bool bad = last < 0;
  if (t.numel() > 0)
    for (int64_t d = 0; d < t.dim(); ++d) {
      bad = bad || t.stride(d) < 0;
      last += (t.size(d) - 1) * t.stride(d);
    }
  const int64_t need = t.numel() > 0 ? (last + 1) * static_cast<int64_t>(t.element_size()) : 0;
  if (bad || (need > 0 && (!t.storage().data() || static_cast<int64_t>(t.storage().nbytes()) < need)))
    fail(path, fmt::format("entry '{}' is damaged: shape {} with offset {} needs {} bytes, its storage has {}", key,
                           shape_of(t), t.storage_offset(), need, t.storage().nbytes()));
}

void check_archive(torch::serialize::InputArchive& archive, const std::string& path, const std::string& prefix) {
  for (const std::string& key : archive.keys()) {
    c10::IValue value;
    if (!archive.try_read(key, value)) continue;
    if (value.isTensor()) {
      check_tensor_storage(path, prefix + key, value.toTensor());
    } else if (value.isModule()) {
      torch::serialize::InputArchive sub;
      if (archive.try_read(key, sub)) check_archive(sub, path, prefix + key + "/");
    }
  }
}

torch::serialize::InputArchive open(const std::string& path) {
  torch::serialize::InputArchive archive = load_archive(path);
  // Checkpoints without meta/layout: layout 1 if they hold the per-block MLPs.
  torch::Tensor layout;
  const int64_t found = archive.try_read("meta/layout", layout) && layout.numel() == 1 ? layout.item<int64_t>()
                        : archive.try_read("param/backbone.blocks.0.temporal.rel.0.weight", layout) ? 1
                                                                                                      : kParameterLayout;
  if (found != kParameterLayout)
    throw CheckpointError("checkpoint '" + path + "' has parameter layout " + std::to_string(found) +
                          (found == 1 ? " (per-block relative-pose MLPs, written before the shared pair embeddings)" : "") +
                          "; this awm reads layout " + std::to_string(kParameterLayout) + ": re-train it");
  return archive;
}

// Architecture limits: a checkpoint beyond them is damaged (and would make
// the model's constructor allocate without bound).
void check_options(const std::string& path, const TokenModelOptions& o) {
  using L = ModelLimits;
  auto count = [&](const char* key, int value, int low, int high, const char* extra = "") {
    if (value < low || value > high) fail(path, fmt::format("has meta/{} = {}, outside [{}, {}]{}", key, value, low, high, extra));
  };
  auto radius = [&](const char* key, double value) {
    if (!(value > 0.0 && value <= L::kMaxRadius))
      fail(path, fmt::format("has meta/{} = {}, outside (0, {}]", key, value, L::kMaxRadius));
  };
  count("hidden", o.hidden, 1, L::kMaxHidden);
  count("heads", o.heads, 1, L::kMaxHeads, " dividing hidden");
  if (o.hidden % o.heads != 0)
    fail(path, fmt::format("has meta/heads = {}, outside [1, {}] dividing hidden", o.heads, L::kMaxHeads));
  count("blocks", o.blocks, 1, L::kMaxBlocks);
  count("vocab_size", o.vocab_size, 2, kMaxTokensPerType);
  count("map_neighbours", o.map_neighbours, 1, L::kMaxNeighbours);
  count("agent_neighbours", o.agent_neighbours, 1, L::kMaxNeighbours);
  count("temporal_window", o.temporal_window, 1, L::kMaxTemporalWindow);
  radius("map_radius", o.map_radius);
  radius("agent_radius", o.agent_radius);
  if (!(o.map_route_ahead >= 0.0 && o.map_route_ahead <= L::kMaxRouteAhead))
    fail(path, fmt::format("has meta/map_route_ahead = {}, outside [0, {}]", o.map_route_ahead, L::kMaxRouteAhead));
}

// A scalar meta entry; anything else is damage.
int64_t meta_int(const std::string& path, const std::string& key, const torch::Tensor& t) {
  if (t.numel() != 1 || t.is_floating_point() || t.is_complex())
    fail(path, "entry '" + key + "' must be one integer, found shape " + shape_of(t));
  return t.item<int64_t>();
}

// Optimiser state by (group, parameter) position, in that order. torch's own
// Optimizer::save keys the state by tensor addresses, so its records come in
// a different order in every process and a resumed run's checkpoint differs
// in bytes from an uninterrupted one's; this layout is the same for the same
// state. Adam and AdamW (the optimisers awm uses) are written this way,
// anything else with torch's own format.
constexpr int64_t kOptimizerLayout = 1;

std::string state_key(const torch::Tensor& p) { return c10::guts::to_string(p.unsafeGetTensorImpl()); }

template <class State>
bool save_adam_state(torch::optim::Optimizer& opt, torch::serialize::OutputArchive& out) {
  out.write("layout", torch::tensor(kOptimizerLayout));
  const auto& groups = opt.param_groups();
  out.write("groups", torch::tensor(int64_t(groups.size())));
  for (size_t g = 0; g < groups.size(); ++g)
    for (size_t i = 0; i < groups[g].params().size(); ++i) {
      const auto it = opt.state().find(state_key(groups[g].params()[i]));
      if (it == opt.state().end()) continue;
      const auto* s = dynamic_cast<const State*>(it->second.get());
      if (!s) return false;
      const std::string k = fmt::format("{}/{}/", g, i);
      out.write(k + "step", torch::tensor(s->step()));
      out.write(k + "exp_avg", s->exp_avg());
      out.write(k + "exp_avg_sq", s->exp_avg_sq());
      if (s->max_exp_avg_sq().defined()) out.write(k + "max_exp_avg_sq", s->max_exp_avg_sq());
    }
  return true;
}

template <class State>
void load_adam_state(torch::optim::Optimizer& opt, torch::serialize::InputArchive& in, const std::string& path,
                     const std::string& name) {
  auto bad = [&](const std::string& what) { fail(path, "optimiser state '" + name + "': " + what); };
  torch::Tensor t;
  if (!in.try_read("groups", t) || t.numel() != 1 || t.item<int64_t>() != int64_t(opt.param_groups().size()))
    bad(fmt::format("does not hold {} parameter groups", opt.param_groups().size()));
  const auto& groups = opt.param_groups();
  for (size_t g = 0; g < groups.size(); ++g)
    for (size_t i = 0; i < groups[g].params().size(); ++i) {
      const torch::Tensor& p = groups[g].params()[i];
      const std::string k = fmt::format("{}/{}/", g, i);
      torch::Tensor step, exp_avg, exp_avg_sq, max_sq;
      if (!in.try_read(k + "step", step)) {
        opt.state().erase(state_key(p));
        continue;
      }
      if (step.numel() != 1 || !in.try_read(k + "exp_avg", exp_avg) || !in.try_read(k + "exp_avg_sq", exp_avg_sq) ||
          exp_avg.sizes() != p.sizes() || exp_avg_sq.sizes() != p.sizes())
        bad(fmt::format("the entry of group {} parameter {} is missing or of another shape than {}", g, i,
                        shape_of(p)));
      auto s = std::make_unique<State>();
      s->step(step.item<int64_t>());
      s->exp_avg(exp_avg.clone());
      s->exp_avg_sq(exp_avg_sq.clone());
      if (in.try_read(k + "max_exp_avg_sq", max_sq)) s->max_exp_avg_sq(max_sq.clone());
      opt.state()[state_key(p)] = std::move(s);
    }
}

void save_optimizer(torch::optim::Optimizer& opt, torch::serialize::OutputArchive& out) {
  if (dynamic_cast<torch::optim::AdamW*>(&opt) && save_adam_state<torch::optim::AdamWParamState>(opt, out)) return;
  if (dynamic_cast<torch::optim::Adam*>(&opt) && save_adam_state<torch::optim::AdamParamState>(opt, out)) return;
  opt.save(out);
}

void load_optimizer(torch::optim::Optimizer& opt, torch::serialize::InputArchive& in, const std::string& path,
                    const std::string& name) {
  torch::Tensor layout;
  if (!in.try_read("layout", layout)) {
    opt.load(in);  // torch's own format (an optimiser other than Adam / AdamW)
  } else if (layout.numel() != 1 || layout.item<int64_t>() != kOptimizerLayout) {
    fail(path, "optimiser state '" + name + "' has an unknown layout");
  } else if (dynamic_cast<torch::optim::AdamW*>(&opt)) {
    load_adam_state<torch::optim::AdamWParamState>(opt, in, path, name);
  } else if (dynamic_cast<torch::optim::Adam*>(&opt)) {
    load_adam_state<torch::optim::AdamParamState>(opt, in, path, name);
  } else {
    fail(path, "optimiser state '" + name + "' is Adam state, the optimiser is not");
  }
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
    } else if (stored.scalar_type() != dst.scalar_type()) {
      problems += "\n  " + prefix + key + ": checkpoint dtype " + std::string(c10::toString(stored.scalar_type())) +
                  ", model " + c10::toString(dst.scalar_type());
    } else if (stored.is_floating_point() && !torch::isfinite(stored).all().item<bool>()) {
      problems += "\n  " + prefix + key + ": holds NaN or infinite values";
    } else {
      copies.push_back({dst, stored});
    }
  };
  for (const auto& p : module.named_parameters()) take("param/" + p.key(), p.value(), false);
  for (const auto& b : module.named_buffers()) take("buffer/" + b.key(), b.value(), true);
  if (!problems.empty())
    throw CheckpointError("checkpoint '" + path + "' does not fit this model (another size or vocabulary?) or is damaged:" + problems);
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
  archive.write("meta/map_route_ahead", torch::tensor(o.map_route_ahead, torch::kFloat64));
  archive.write("meta/role_embeddings", torch::tensor(int64_t(o.role_embeddings)));
  archive.write("meta/ego_history", torch::tensor(int64_t(o.ego_history)));
  archive.write("meta/ego_tokens", torch::tensor(int64_t(o.ego_tokens)));
  archive.write("meta/lead_input", torch::tensor(int64_t(o.lead_input)));
  archive.write("meta/lane_input", torch::tensor(int64_t(o.lane_input)));
  archive.write("meta/step", torch::tensor(step));
  archive.write("meta/layout", torch::tensor(kParameterLayout));
  for (const auto& p : model->named_parameters()) archive.write("param/" + p.key(), p.value().detach());
  for (const auto& b : model->named_buffers()) archive.write("buffer/" + b.key(), b.value(), /*is_buffer=*/true);
  if (optimizer) {
    torch::serialize::OutputArchive opt;
    save_optimizer(*optimizer, opt);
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
      save_optimizer(*opt, a);
      archive.write("optimizer/" + name, a);
    }
    for (const auto& [name, text] : extras->text)
      archive.write("text/" + name, torch::from_blob(const_cast<char*>(text.data()), {int64_t(text.size())}, torch::kUInt8).clone());
  }
  save_archive(path, archive);
}

void save_archive(const std::string& path, torch::serialize::OutputArchive& archive) {
  // Serialised in memory, so that an I/O error is ours to report (torch's
  // file writer can throw from its destructor, which terminates).
  std::ostringstream stream;
  archive.save_to(stream);
  std::string bytes = std::move(stream).str();
  append_checkpoint_footer(&bytes);
  try {
    write_file_atomic(path, bytes);
  } catch (const std::runtime_error& e) {
    throw CheckpointError(std::string("checkpoint: ") + e.what());
  }
}

void append_checkpoint_footer(std::string* archive_bytes) {
  const uint64_t hash = fnv1a64(archive_bytes->data(), archive_bytes->size());
  const uint64_t length = archive_bytes->size();
  archive_bytes->append(kFooterMagic, 8);
  put_u64(archive_bytes, length);
  put_u64(archive_bytes, hash);
}

torch::serialize::InputArchive load_archive(const std::string& path) {
  const std::string bytes = read_verified(path);
  torch::serialize::InputArchive archive;
  try {
    archive.load_from(bytes.data(), bytes.size());
    check_archive(archive, path, "");
  } catch (const CheckpointError&) {
    throw;
  } catch (const std::exception& e) {
    fail(path, "is not readable: " + std::string(e.what()).substr(0, 200));
  }
  return archive;
}

TokenModelOptions read_checkpoint_options(const std::string& path) {
  torch::serialize::InputArchive archive = open(path);
  TokenModelOptions o;
  for (const auto& [name, member] : kIntOptions) {
    const std::string key = std::string("meta/") + name;
    torch::Tensor t;
    if (!archive.try_read(key, t))
      throw CheckpointError("checkpoint '" + path + "' has no '" + key + "': not an awm token-model checkpoint");
    const int64_t v = meta_int(path, key, t);
    if (v < std::numeric_limits<int>::min() || v > std::numeric_limits<int>::max())
      fail(path, fmt::format("has {} = {}, not an int", key, v));
    o.*member = static_cast<int>(v);
  }
  auto real = [&](const char* key, double* out) {
    torch::Tensor t;
    if (!archive.try_read(key, t)) return;
    if (t.numel() != 1 || !t.is_floating_point()) fail(path, std::string("entry '") + key + "' must be one float");
    *out = t.item<double>();
  };
  real("meta/map_radius", &o.map_radius);
  real("meta/agent_radius", &o.agent_radius);
  real("meta/map_route_ahead", &o.map_route_ahead);  // absent before 2026-12-22: 0, the nearest to the ego
  for (auto [key, flag] : {std::pair{"meta/role_embeddings", &o.role_embeddings}, std::pair{"meta/ego_history", &o.ego_history},
                           std::pair{"meta/ego_tokens", &o.ego_tokens}, std::pair{"meta/lead_input", &o.lead_input},
                           std::pair{"meta/lane_input", &o.lane_input}})
    if (torch::Tensor f; archive.try_read(key, f)) *flag = meta_int(path, key, f) != 0;
  check_options(path, o);
  return o;
}

int64_t load_checkpoint(const std::string& path, TokenModel& model, torch::optim::Optimizer* optimizer) {
  torch::serialize::InputArchive archive = open(path);
  load_module(archive, path, "", *model);
  if (optimizer) {
    torch::serialize::InputArchive opt;
    if (!archive.try_read("optimizer", opt)) throw CheckpointError("checkpoint '" + path + "' has no optimiser state to resume");
    load_optimizer(*optimizer, opt, path, "optimizer");
  }
  torch::Tensor step;
  return archive.try_read("meta/step", step) ? meta_int(path, "meta/step", step) : 0;
}

void load_checkpoint_extras(const std::string& path, CheckpointExtras* extras) {
  torch::serialize::InputArchive archive = open(path);
  for (auto& [name, module] : extras->modules) load_module(archive, path, "module/" + name + "/", *module);
  for (auto& [name, opt] : extras->optimizers) {
    torch::serialize::InputArchive a;
    if (!archive.try_read("optimizer/" + name, a))
      throw CheckpointError("checkpoint '" + path + "' has no optimiser state 'optimizer/" + name + "' to resume");
    load_optimizer(*opt, a, path, "optimizer/" + name);
  }
  for (auto& [name, text] : extras->text) {
    torch::Tensor t;
    if (!archive.try_read("text/" + name, t)) throw CheckpointError("checkpoint '" + path + "' has no 'text/" + name + "'");
    if (t.dim() != 1 || t.scalar_type() != torch::kUInt8)
      fail(path, "entry 'text/" + name + "' must be a byte vector, found shape " + shape_of(t));
    t = t.contiguous();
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
