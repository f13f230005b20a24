#include "rollout/motion_tokens.h"

#include <unistd.h>

#include <algorithm>
#include <cmath>
#include <cstring>
#include <filesystem>
#include <unordered_map>

#include <fmt/format.h>

#include "core/hdf5_handles.h"
#include "core/random.h"

namespace awm {

MotionToken straight_token(double length) {
  MotionToken t;
  for (int j = 0; j < kStepsPerToken; ++j) t.poses[j] = Pose2(length * (j + 1) / kStepsPerToken, 0.0, 0.0);
  return t;
}

namespace {

constexpr const char* kFormat = "awm-tokens";
constexpr int kVersion = 1;

void box_corners(const Pose2& p, double length, double width, std::array<Vec2, 4>* out) {
  const double hl = 0.5 * length, hw = 0.5 * width;
  (*out)[0] = p.transform({hl, hw});
  (*out)[1] = p.transform({-hl, hw});
  (*out)[2] = p.transform({-hl, -hw});
  (*out)[3] = p.transform({hl, -hw});
}

double mean_corner_gap(const std::array<Vec2, 4>& a, const std::array<Vec2, 4>& b) {
  double d = 0.0;
  for (int i = 0; i < 4; ++i) d += (a[i] - b[i]).norm();
  return 0.25 * d;
}

Pose2 state_pose(const AgentState& s) { return {s.x, s.y, s.heading}; }

}  // namespace

double corner_distance(const Pose2& a, const Pose2& b, double length, double width) {
  std::array<Vec2, 4> ca, cb;
  box_corners(a, length, width, &ca);
  box_corners(b, length, width, &cb);
  return mean_corner_gap(ca, cb);
}

void TokenVocabulary::finalize() {
  for (int t = 0; t < kNumTokenTypes; ++t) {
    end_corners_[t].resize(tokens[t].size());
    for (size_t k = 0; k < tokens[t].size(); ++k) box_corners(tokens[t][k].end(), box[t][0], box[t][1], &end_corners_[t][k]);
  }
}

int TokenVocabulary::nearest(int type, const Pose2& from, const Pose2& target, double* distance) const {
  // The metric is rigid-motion invariant: compare in the frame of `from`.
  std::array<Vec2, 4> goal;
  box_corners(from.relative(target), box[type][0], box[type][1], &goal);
  const auto& corners = end_corners_[type];
  int best = -1;
  double best_d = 1e300;
  for (size_t k = 0; k < corners.size(); ++k) {
    const double d = mean_corner_gap(corners[k], goal);
    if (d < best_d) {
      best_d = d;
      best = static_cast<int>(k);
    }
  }
  if (distance) *distance = best_d;
  return best;
}

std::vector<int> TokenVocabulary::nearest_k(int type, const Pose2& from, const Pose2& target, int k) const {
  std::array<Vec2, 4> goal;
  box_corners(from.relative(target), box[type][0], box[type][1], &goal);
  const auto& corners = end_corners_[type];
  std::vector<std::pair<double, int>> d(corners.size());
  for (size_t i = 0; i < corners.size(); ++i) d[i] = {mean_corner_gap(corners[i], goal), static_cast<int>(i)};
  const size_t n = std::min<size_t>(d.size(), static_cast<size_t>(std::max(0, k)));
  std::partial_sort(d.begin(), d.begin() + n, d.end());
  std::vector<int> out(n);
  for (size_t i = 0; i < n; ++i) out[i] = d[i].second;
  return out;
}

SegmentSampler::SegmentSampler(const KDisksOptions& options)
    : options_(options), rng_(derive_seed(options.seed, 77)) {}

void SegmentSampler::add(const Scene& scene) {
  for (const Agent& agent : scene.agents) {
    const int type = token_type_index(agent.type);
    if (type < 0) continue;
    for (int s0 = 0; s0 + kStepsPerToken < scene.num_steps; s0 += kStepsPerToken) {
      bool valid = true;
      for (int j = 0; j <= kStepsPerToken && valid; ++j) valid = agent.valid[s0 + j];
      if (!valid) continue;
      MotionToken seg;
      const Pose2 start = state_pose(agent.states[s0]);
      for (int j = 1; j <= kStepsPerToken; ++j) seg.poses[j - 1] = start.relative(state_pose(agent.states[s0 + j]));
      const long n = ++seen_[type];
      if (static_cast<long>(segments_[type].size()) < options_.max_samples) {
        segments_[type].push_back(seg);
      } else {
        const long j = static_cast<long>(rng_.uniform() * n);
        if (j < options_.max_samples) segments_[type][j] = seg;
      }
    }
  }
}

TokenVocabulary build_vocabulary(const std::vector<Scene>& scenes, const KDisksOptions& options) {
  SegmentSampler sampler(options);
  for (const Scene& s : scenes) sampler.add(s);
  return build_vocabulary(sampler.segments(), options);
}

TokenVocabulary build_vocabulary(const std::array<std::vector<MotionToken>, kNumTokenTypes>& segments,
                                 const KDisksOptions& options) {
  if (options.vocab_size < 1) throw TokenError("vocab_size must be >= 1");
  TokenVocabulary vocab;
  for (int type = 0; type < kNumTokenTypes; ++type) {
    const std::vector<MotionToken>& cand = segments[type];
    const size_t n = cand.size();
    if (n == 0) continue;
    const double length = vocab.box[type][0], width = vocab.box[type][1];
    std::vector<std::array<Vec2, 4>> corners(n);
    for (size_t i = 0; i < n; ++i) box_corners(cand[i].end(), length, width, &corners[i]);
    std::vector<size_t> order(n);
    for (size_t i = 0; i < n; ++i) order[i] = i;
    Rng rng(derive_seed(options.seed, static_cast<uint64_t>(type)));
    for (size_t i = n - 1; i > 0; --i) std::swap(order[i], order[static_cast<size_t>(rng.uniform() * (i + 1))]);

    // One k-disks pass at radius delta; centre distance <= corner distance,
    // so a grid of cell delta on end positions finds every neighbour.
    auto pass = [&](double delta, size_t cap) {
      std::unordered_map<uint64_t, std::vector<size_t>> grid;
      // The cell (cx, cy) as one word; unsigned, since shifting a negative
      // signed value is undefined.
      auto cell = [](int64_t cx, int64_t cy) {
        return (static_cast<uint64_t>(cx) << 32) ^ (static_cast<uint64_t>(cy) & 0xffffffffu);
      };
      auto key = [&](double x, double y) {
        return cell(static_cast<int64_t>(std::floor(x / delta)), static_cast<int64_t>(std::floor(y / delta)));
      };
      for (size_t i = 0; i < n; ++i) grid[key(cand[i].end().x, cand[i].end().y)].push_back(i);
      std::vector<uint8_t> alive(n, 1);
      std::vector<size_t> picked;
      for (size_t idx : order) {
        if (!alive[idx]) continue;
        picked.push_back(idx);
        if (picked.size() >= cap) break;
        const Pose2& e = cand[idx].end();
        const int64_t cx = static_cast<int64_t>(std::floor(e.x / delta)), cy = static_cast<int64_t>(std::floor(e.y / delta));
        for (int64_t dx = -1; dx <= 1; ++dx)
          for (int64_t dy = -1; dy <= 1; ++dy) {
            auto it = grid.find(cell(cx + dx, cy + dy));
            if (it == grid.end()) continue;
            for (size_t j : it->second)
              if (alive[j] && mean_corner_gap(corners[idx], corners[j]) < delta) alive[j] = 0;
          }
      }
      return picked;
    };
    // The largest radius (geometric steps) that still yields vocab_size tokens.
    const size_t want = static_cast<size_t>(options.vocab_size);
    double delta = 2.0;
    std::vector<size_t> picked = pass(delta, want);
    while (picked.size() < want && delta > 1e-3) {
      delta *= 0.7;
      picked = pass(delta, want);
    }
    for (size_t idx : picked) vocab.tokens[type].push_back(cand[idx]);
  }
  vocab.finalize();
  return vocab;
}

TokenizedAgent tokenize_agent(const TokenVocabulary& vocab, const Agent& agent, int first_step, const TokenNoise& noise,
                              int end_step) {
  TokenizedAgent out;
  const int type = token_type_index(agent.type);
  const int steps = static_cast<int>(agent.states.size());
  if (type < 0 || vocab.size(type) == 0) return out;
  const int n_tok = steps > 0 ? (steps - 1) / kStepsPerToken : 0;
  out.tokens.assign(n_tok, -1);
  out.targets.assign(n_tok, -1);
  out.end_error.assign(n_tok, 0.0);
  out.reconstructed.assign(steps, Pose2());
  const int last = end_step >= 0 ? std::min(n_tok, end_step / kStepsPerToken) : n_tok;
  bool have = false;
  Pose2 hat;
  for (int t = first_step / kStepsPerToken; t < last; ++t) {
    const int s0 = t * kStepsPerToken, s1 = s0 + kStepsPerToken;
    bool valid = true;
    for (int j = s0; j <= s1 && valid; ++j) valid = agent.valid[j];
    if (!valid) {
      have = false;
      continue;
    }
    if (!have) {
      hat = state_pose(agent.states[s0]);
      out.reconstructed[s0] = hat;
      have = true;
    }
    const Pose2 target = state_pose(agent.states[s1]);
    int k;
    if (noise.top_k > 1) {  // nearest first: near[0] is what nearest() returns
      const std::vector<int> near = vocab.nearest_k(type, hat, target, noise.top_k);
      out.targets[t] = near[0];
      k = near[Rng(derive_seed(noise.seed, static_cast<uint64_t>(t))).uniform_int(0, static_cast<int>(near.size()) - 1)];
    } else {
      k = out.targets[t] = vocab.nearest(type, hat, target);
    }
    out.tokens[t] = k;
    const MotionToken& tok = vocab.tokens[type][k];
    for (int j = 1; j <= kStepsPerToken; ++j) out.reconstructed[s0 + j] = hat.compose(tok.poses[j - 1]);
    hat = out.reconstructed[s1];
    out.end_error[t] = corner_distance(hat, target, vocab.box[type][0], vocab.box[type][1]);
  }
  return out;
}

ReconstructionError reconstruction_error(const TokenVocabulary& vocab, const std::vector<Scene>& scenes,
                                         int horizon_steps) {
  ReconstructionError r;
  std::array<double, kNumTokenTypes> corner_sum = {}, ade_sum = {}, fde_sum = {};
  for (const Scene& scene : scenes) {
    const int h = scene.history_steps - scene.history_steps % kStepsPerToken;
    for (const Agent& agent : scene.agents) {
      const int type = token_type_index(agent.type);
      if (type < 0 || vocab.size(type) == 0) continue;
      const TokenizedAgent whole = tokenize_agent(vocab, agent);
      for (size_t t = 0; t < whole.tokens.size(); ++t)
        if (whole.tokens[t] >= 0) {
          corner_sum[type] += whole.end_error[t];
          ++r.tokens[type];
        }
      // ADE / FDE: tokens from the current step, as a model would emit them.
      const int end = h + horizon_steps;
      if (end >= scene.num_steps) continue;
      bool valid = true;
      for (int s = h; s <= end && valid; ++s) valid = agent.valid[s];
      if (!valid) continue;
      const TokenizedAgent ahead = tokenize_agent(vocab, agent, h);
      double ade = 0.0;
      for (int s = h + 1; s <= end; ++s)
        ade += (ahead.reconstructed[s].position() - Vec2(agent.states[s].x, agent.states[s].y)).norm();
      ade_sum[type] += ade / horizon_steps;
      fde_sum[type] += (ahead.reconstructed[end].position() - Vec2(agent.states[end].x, agent.states[end].y)).norm();
      ++r.agents[type];
    }
  }
  for (int t = 0; t < kNumTokenTypes; ++t) {
    r.corner[t] = r.tokens[t] ? corner_sum[t] / r.tokens[t] : 0.0;
    r.ade[t] = r.agents[t] ? ade_sum[t] / r.agents[t] : 0.0;
    r.fde[t] = r.agents[t] ? fde_sum[t] / r.agents[t] : 0.0;
  }
  return r;
}

void save_vocabulary(const std::string& path, const TokenVocabulary& vocab) {
  using namespace h5;
  init_hdf5();
  validate_vocabulary(vocab, "cannot write token vocabulary '" + path + "'");
  namespace fs = std::filesystem;
  std::error_code ec;
  if (fs::path(path).has_parent_path()) fs::create_directories(fs::path(path).parent_path(), ec);
  const std::string tmp = path + ".tmp." + std::to_string(getpid());
  auto fail = [&](const std::string& what) {
    fs::remove(tmp, ec);
    throw TokenError("cannot write token vocabulary '" + path + "': " + what + hdf5_detail());
  };
  {
    PlistH fcpl(H5Pcreate(H5P_FILE_CREATE));
    H5Pset_obj_track_times(fcpl.get(), 0);
    PlistH fapl(checksummed_file_access());
    FileH file(H5Fcreate(tmp.c_str(), H5F_ACC_TRUNC, fcpl.get(), fapl.get()));
    if (!file.valid()) fail("create failed");
    auto attr_int = [&](hid_t obj, const char* name, int32_t v) {
      SpaceH sp(H5Screate(H5S_SCALAR));
      AttrH a(H5Acreate2(obj, name, H5T_STD_I32LE, sp.get(), H5P_DEFAULT, H5P_DEFAULT));
      if (!a.valid() || H5Awrite(a.get(), H5T_NATIVE_INT32, &v) < 0) fail(std::string("attribute ") + name);
    };
    {
      TypeH str(H5Tcopy(H5T_C_S1));
      H5Tset_size(str.get(), std::strlen(kFormat));
      SpaceH sp(H5Screate(H5S_SCALAR));
      AttrH a(H5Acreate2(file.get(), "format", str.get(), sp.get(), H5P_DEFAULT, H5P_DEFAULT));
      if (!a.valid() || H5Awrite(a.get(), str.get(), kFormat) < 0) fail("attribute format");
    }
    attr_int(file.get(), "format_version", kVersion);
    attr_int(file.get(), "steps_per_token", kStepsPerToken);
    for (int t = 0; t < kNumTokenTypes; ++t) {
      const hsize_t dims[3] = {vocab.tokens[t].size(), kStepsPerToken, 3};
      std::vector<float> data;
      data.reserve(dims[0] * dims[1] * 3);
      for (const MotionToken& tok : vocab.tokens[t])
        for (const Pose2& p : tok.poses) {
          data.push_back(static_cast<float>(p.x));
          data.push_back(static_cast<float>(p.y));
          data.push_back(static_cast<float>(p.heading));
        }
      SpaceH sp(H5Screate_simple(3, dims, nullptr));
      PlistH dcpl(H5Pcreate(H5P_DATASET_CREATE));
      H5Pset_obj_track_times(dcpl.get(), 0);
      DatasetH ds(H5Dcreate2(file.get(), token_type_name(t), H5T_IEEE_F32LE, sp.get(), H5P_DEFAULT, dcpl.get(), H5P_DEFAULT));
      if (!ds.valid() || (!data.empty() && H5Dwrite(ds.get(), H5T_NATIVE_FLOAT, H5S_ALL, H5S_ALL, H5P_DEFAULT, data.data()) < 0))
        fail(std::string("dataset ") + token_type_name(t));
      const hsize_t two = 2;
      SpaceH asp(H5Screate_simple(1, &two, nullptr));
      AttrH a(H5Acreate2(ds.get(), "box_length_width", H5T_IEEE_F64LE, asp.get(), H5P_DEFAULT, H5P_DEFAULT));
      if (!a.valid() || H5Awrite(a.get(), H5T_NATIVE_DOUBLE, vocab.box[t].data()) < 0) fail("attribute box_length_width");
    }
    if (!file.close()) fail("close failed");
  }
  fs::rename(tmp, path, ec);
  if (ec) fail(ec.message());
}

namespace {

// Sane limits of a vocabulary file; anything beyond is corruption.
constexpr double kMaxTokenDisplacement = 60.0;  // metres in 0.5 s (120 m/s)
constexpr double kMaxTokenHeading = 2.0 * M_PI;
constexpr double kMaxBoxSide = 40.0;

// Reads attribute `name` of `obj` as exactly `n` numbers of class `cls`
// into `out` (as `mem_type`); the shape is checked before anything is read.
void read_numeric_attr(hid_t obj, const char* name, H5T_class_t cls, hid_t mem_type, hssize_t n, void* out,
                       const std::function<TokenError(const std::string&)>& fail) {
  using namespace h5;
  h5::AttrH a(H5Aopen(obj, name, H5P_DEFAULT));
  if (!a.valid()) throw fail(std::string("cannot open attribute '") + name + "'");
  h5::TypeH type(H5Aget_type(a.get()));
  h5::SpaceH space(H5Aget_space(a.get()));
  const hssize_t count = H5Sget_simple_extent_npoints(space.get());
  if (H5Tget_class(type.get()) != cls || count != n)
    throw fail(std::string("attribute '") + name + "' must hold " + std::to_string(n) + " " +
               (cls == H5T_INTEGER ? "integer" : "float") + (n == 1 ? "" : "s") + ", found " +
               std::to_string(count) + " of another kind or count");
  if (H5Aread(a.get(), mem_type, out) < 0) throw fail(std::string("cannot read attribute '") + name + "'");
}

}  // namespace

void validate_vocabulary(const TokenVocabulary& vocab, const std::string& where) {
  auto fail = [&](const std::string& what) { throw TokenError(where + ": " + what); };
  for (int t = 0; t < kNumTokenTypes; ++t) {
    const auto& tokens = vocab.tokens[t];
    const std::string name = token_type_name(t);
    // The ego is a vehicle: its vocabulary must offer a choice. Other
    // types may have few tokens (or none: no logged motion).
    if (t == 0 && tokens.size() < 2)
      fail(fmt::format("the {} vocabulary has {} token{}; it needs at least 2", name, tokens.size(),
                       tokens.size() == 1 ? "" : "s"));
    if (tokens.size() > static_cast<size_t>(kMaxTokensPerType))
      fail(fmt::format("the {} vocabulary has {} tokens, more than {}", name, tokens.size(), kMaxTokensPerType));
    for (size_t k = 0; k < tokens.size(); ++k)
      for (int j = 0; j < kStepsPerToken; ++j) {
        const Pose2& p = tokens[k].poses[j];
        if (!std::isfinite(p.x) || !std::isfinite(p.y) || !std::isfinite(p.heading) ||
            std::hypot(p.x, p.y) > kMaxTokenDisplacement || std::abs(p.heading) > kMaxTokenHeading)
          fail(fmt::format("{} token {}, pose {}: ({}, {}, {}) is not a finite motion within {} m / {:.2f} rad",
                           name, k, j, p.x, p.y, p.heading, kMaxTokenDisplacement, kMaxTokenHeading));
      }
    std::vector<size_t> order(tokens.size());
    for (size_t k = 0; k < order.size(); ++k) order[k] = k;
    auto key = [&](size_t k) {
      std::array<double, 3 * kStepsPerToken> v;
      for (int j = 0; j < kStepsPerToken; ++j) {
        v[3 * j] = tokens[k].poses[j].x;
        v[3 * j + 1] = tokens[k].poses[j].y;
        v[3 * j + 2] = tokens[k].poses[j].heading;
      }
      return v;
    };
    std::sort(order.begin(), order.end(), [&](size_t a, size_t b) { return key(a) < key(b); });
    for (size_t i = 1; i < order.size(); ++i)
      if (key(order[i]) == key(order[i - 1]))
        fail(fmt::format("{} tokens {} and {} are identical", name, std::min(order[i], order[i - 1]),
                         std::max(order[i], order[i - 1])));
    for (int d = 0; d < 2; ++d)
      if (!std::isfinite(vocab.box[t][d]) || vocab.box[t][d] <= 0.0 || vocab.box[t][d] > kMaxBoxSide)
        fail(fmt::format("the {} reference box {} x {} is not a positive size up to {} m", name, vocab.box[t][0],
                         vocab.box[t][1], kMaxBoxSide));
  }
}

TokenVocabulary load_vocabulary(const std::string& path) {
  using namespace h5;
  init_hdf5();
  const std::function<TokenError(const std::string&)> fail = [&](const std::string& what) -> TokenError {
    return TokenError("token vocabulary '" + path + "': " + what + hdf5_detail());
  };
  std::error_code ec;
  if (!std::filesystem::exists(path, ec)) throw fail("not found (run `awm tokenize` first)");
  if (!std::filesystem::is_regular_file(path, ec)) throw fail("not a regular file");
  if (H5Fis_hdf5(path.c_str()) <= 0) throw fail("not an HDF5 file");
  FileH file(H5Fopen(path.c_str(), H5F_ACC_RDONLY, H5P_DEFAULT));
  if (!file.valid()) throw fail("cannot open");
  {
    if (H5Aexists(file.get(), "format") <= 0) throw fail("no 'format' attribute: not a token vocabulary");
    AttrH a(H5Aopen(file.get(), "format", H5P_DEFAULT));
    TypeH ft(H5Aget_type(a.get()));
    SpaceH fs_(H5Aget_space(a.get()));
    if (!a.valid() || H5Tget_class(ft.get()) != H5T_STRING || H5Tis_variable_str(ft.get()) != 0 ||
        H5Sget_simple_extent_npoints(fs_.get()) != 1)
      throw fail("attribute 'format' must be one fixed-length string");
    const size_t len = H5Tget_size(ft.get());
    if (len == 0 || len > 256) throw fail("attribute 'format' has length " + std::to_string(len));
    std::string value(len, '\0');
    TypeH mt(H5Tcopy(H5T_C_S1));
    H5Tset_size(mt.get(), len);
    if (H5Aread(a.get(), mt.get(), value.data()) < 0) throw fail("unreadable 'format'");
    value.erase(std::find(value.begin(), value.end(), '\0'), value.end());
    if (value != kFormat) throw fail("format is '" + value + "', expected '" + kFormat + "'");
  }
  int32_t version = -1;
  if (H5Aexists(file.get(), "format_version") > 0)
    read_numeric_attr(file.get(), "format_version", H5T_INTEGER, H5T_NATIVE_INT32, 1, &version, fail);
  if (version != kVersion)
    throw fail("format version " + std::to_string(version) + " is not supported (supported: " + std::to_string(kVersion) + ")");
  TokenVocabulary vocab;
  for (int t = 0; t < kNumTokenTypes; ++t) {
    const std::string name = std::string("/") + token_type_name(t);
    if (H5Lexists(file.get(), token_type_name(t), H5P_DEFAULT) <= 0) throw fail("missing dataset " + name);
    DatasetH ds(H5Dopen2(file.get(), token_type_name(t), H5P_DEFAULT));
    if (!ds.valid()) throw fail(name + " is not a dataset");
    TypeH dt(H5Dget_type(ds.get()));
    if (H5Tget_class(dt.get()) != H5T_FLOAT || (H5Tget_size(dt.get()) != 4 && H5Tget_size(dt.get()) != 8))
      throw fail(name + " must hold 4- or 8-byte floats");
    SpaceH sp(H5Dget_space(ds.get()));
    hsize_t dims[3] = {0, 0, 0};
    if (H5Sget_simple_extent_ndims(sp.get()) != 3 || H5Sget_simple_extent_dims(sp.get(), dims, nullptr) < 0 ||
        dims[1] != kStepsPerToken || dims[2] != 3)
      throw fail(name + " must have shape [K, 5, 3]");
    if (dims[0] > static_cast<hsize_t>(kMaxTokensPerType))
      throw fail(name + " declares " + std::to_string(dims[0]) + " tokens, more than " +
                 std::to_string(kMaxTokensPerType));
    std::vector<float> data(dims[0] * dims[1] * dims[2]);
    const hsize_t declared = data.size() * H5Tget_size(dt.get());
    if (hsize_t stored = 0; stores_fewer_bytes(ds.get(), declared, &stored))
      throw fail(name + " declares " + std::to_string(declared) + " bytes but stores " + std::to_string(stored) +
                 ": the file is damaged");
    if (!data.empty() && H5Dread(ds.get(), H5T_NATIVE_FLOAT, H5S_ALL, H5S_ALL, H5P_DEFAULT, data.data()) < 0)
      throw fail("cannot read " + name);
    vocab.tokens[t].resize(dims[0]);
    for (hsize_t k = 0; k < dims[0]; ++k)
      for (int j = 0; j < kStepsPerToken; ++j) {
        const float* p = &data[(k * kStepsPerToken + j) * 3];
        vocab.tokens[t][k].poses[j] = Pose2(p[0], p[1], p[2]);
      }
    if (H5Aexists(ds.get(), "box_length_width") > 0)
      read_numeric_attr(ds.get(), "box_length_width", H5T_FLOAT, H5T_NATIVE_DOUBLE, 2, vocab.box[t].data(),
                        [&](const std::string& what) { return fail(name + ": " + what); });
  }
  validate_vocabulary(vocab, "token vocabulary '" + path + "'");
  vocab.finalize();
  return vocab;
}

void TokenizerConfig::validate() const {
  if (vocab_size < 2) throw std::invalid_argument("tokens.vocab_size must be >= 2, got " + std::to_string(vocab_size));
  if (max_samples < vocab_size)
    throw std::invalid_argument("tokens.max_samples (" + std::to_string(max_samples) +
                                ") must be >= tokens.vocab_size (" + std::to_string(vocab_size) + ")");
}

void sample_segments(const DatasetReader& reader, SegmentSampler* sampler, const std::function<void(long)>& progress) {
  for (size_t b = 0; b < reader.size(); b += 256) {
    const size_t end = std::min(reader.size(), b + 256);
    for (const Scene& s : reader.read_range(b, end)) sampler->add(s);
    if (progress) progress(static_cast<long>(end));
  }
}

}  // namespace awm
