// awm_fuzz: a seeded mutation fuzzer of the file readers a user hands input
// to (scene HDF5, token HDF5, checkpoints, YAML configs). Each input is a
// seed file mutated by a deterministic RNG and fed to the reader; the reader
// must either accept it or throw its own error type naming the file. Any
// other exception (std::bad_alloc, a raw torch error), a crash or an input
// that runs past --timeout-ms (a hang) fails the run. Each input is read in
// a forked child, so that the run counts them all and keeps their inputs
// under --out. Seeds are made in-process (generated scenes, their
// vocabulary, a small model, the embedded smoke config): CI needs no data.
//
//   awm_fuzz --target scenes|tokens|checkpoint|config [--inputs N]
//            [--seconds S] [--seed K] [--timeout-ms T] [--out DIR]
//            [--anywhere]
//
// Scene and token files are mutated inside their datasets' raw data (the
// values the readers validate); --anywhere mutates any byte, libhdf5's own
// metadata parsing included. Configs get byte mutations and, in half the
// inputs, a scalar replaced by an edge value or a line dropped or doubled.
// Checkpoints are mutated anywhere (their footer checksum must catch every
// change) and, with --anywhere, re-footered so that the mutated archive
// reaches torch's own parser.
#include <hdf5.h>
#include <signal.h>
#include <sys/wait.h>
#include <unistd.h>

#include <chrono>
#include <cstdio>
#include <cstring>
#include <filesystem>
#include <fstream>
#include <functional>
#include <sstream>
#include <string>
#include <vector>

#include <fmt/format.h>

#include "cli/awm_config.h"
#include "core/config.h"
#include "core/random.h"
#include "models/checkpoint.h"
#include "rollout/motion_tokens.h"
#include "scenario/dataset.h"
#include "scenario/scenario_generator.h"

namespace {

using namespace awm;
namespace fs = std::filesystem;

std::string read_bytes(const std::string& path) {
  std::ifstream in(path, std::ios::binary);
  std::ostringstream s;
  s << in.rdbuf();
  return s.str();
}
void write_bytes(const std::string& path, const std::string& bytes) {
  std::ofstream out(path, std::ios::binary | std::ios::trunc);
  out.write(bytes.data(), static_cast<std::streamsize>(bytes.size()));
}

// Byte ranges of an HDF5 file holding dataset raw data and attribute values.
struct Regions {
  std::vector<std::pair<uint64_t, uint64_t>> data;  // [offset, offset + size)
};
herr_t collect(hid_t obj, const char* name, const H5O_info_t* info, void* op) {
  if (info->type != H5O_TYPE_DATASET) return 0;
  hid_t d = H5Dopen2(obj, name, H5P_DEFAULT);
  if (d < 0) return 0;
  const haddr_t off = H5Dget_offset(d);
  const hsize_t size = H5Dget_storage_size(d);
  if (off != HADDR_UNDEF && size > 0) static_cast<Regions*>(op)->data.push_back({off, off + size});
  H5Dclose(d);
  return 0;
}
Regions data_regions(const std::string& path) {
  Regions r;
  hid_t f = H5Fopen(path.c_str(), H5F_ACC_RDONLY, H5P_DEFAULT);
  if (f >= 0) {
    H5Ovisit2(f, H5_INDEX_NAME, H5_ITER_NATIVE, collect, &r, H5O_INFO_BASIC);
    H5Fclose(f);
  }
  return r;
}

// Values that break readers: zero, all ones, sign and size edges, float
// edges (NaN, inf, 1e30, -0), in 1, 4 and 8 bytes.
const uint64_t kInteresting[] = {0,          1,          0xff,       0x7f,       0x80,        0xffffffffull,
                                 0x7fffffff, 0x80000000, 0x7f800000, 0x7fc00000, 0x7149f2ca,  0xff800000,
                                 0x80000000, 0xffffffffffffffffull, 0x7fffffffffffffffull, 0x4000000000000000ull,
                                 1u << 31,   65536,      1000000};

void mutate(std::string& b, Rng& rng, const Regions* regions, bool anywhere) {
  if (b.empty()) return;
  const int count = 1 + static_cast<int>(rng.uniform() * 8);
  for (int m = 0; m < count; ++m) {
    uint64_t lo = 0, hi = b.size();
    if (regions && !regions->data.empty() && !anywhere) {
      const auto& r = regions->data[static_cast<size_t>(rng.uniform() * regions->data.size())];
      lo = std::min<uint64_t>(r.first, b.size());
      hi = std::min<uint64_t>(r.second, b.size());
      if (hi <= lo) continue;
    }
    const uint64_t at = lo + static_cast<uint64_t>(rng.uniform() * (hi - lo));
    const double kind = rng.uniform();
    if (kind < 0.3) {
      b[at] = static_cast<char>(b[at] ^ (1 << static_cast<int>(rng.uniform() * 8)));
    } else if (kind < 0.5) {
      b[at] = static_cast<char>(rng.uniform() * 256);
    } else if (kind < 0.85) {
      const uint64_t v = kInteresting[static_cast<size_t>(rng.uniform() * std::size(kInteresting))];
      const int width = rng.uniform() < 0.5 ? 4 : 8;
      for (int k = 0; k < width && at + k < hi; ++k) b[at + k] = static_cast<char>((v >> (8 * k)) & 0xff);
    } else if (kind < 0.95) {
      const uint64_t from = lo + static_cast<uint64_t>(rng.uniform() * (hi - lo));
      const uint64_t len = std::min<uint64_t>({static_cast<uint64_t>(1 + rng.uniform() * 64), hi - at, hi - from});
      std::memmove(&b[at], &b[from], len);
    } else if (anywhere) {
      b.resize(at);  // truncation
      return;
    }
  }
}

// YAML-aware edits: a scalar value replaced by an edge value, or a line
// dropped or doubled.
void mutate_text(std::string& b, Rng& rng) {
  static const char* const kValues[] = {"-1", "0", "1e300", ".nan", ".inf", "-.inf", "99999999999", "2147483648",
                                        "\"\"", "[]", "{}", "~", "true", "[1, [2, [3]]]", "x: y", "&a 1", "*a"};
  std::vector<size_t> lines = {0};
  for (size_t i = 0; i < b.size(); ++i)
    if (b[i] == '\n') lines.push_back(i + 1);
  const size_t l = lines[static_cast<size_t>(rng.uniform() * lines.size())];
  const size_t end = std::min(b.find('\n', l), b.size());
  const double kind = rng.uniform();
  if (kind < 0.7) {
    const size_t colon = b.find(": ", l);
    if (colon == std::string::npos || colon >= end) return;
    b.replace(colon + 2, end - colon - 2, kValues[static_cast<size_t>(rng.uniform() * std::size(kValues))]);
  } else if (kind < 0.85) {
    b.erase(l, std::min(end + 1, b.size()) - l);
  } else {
    b.insert(l, b.substr(l, std::min(end + 1, b.size()) - l));
  }
}

struct Target {
  std::string seed_file;
  std::function<void(const std::string&)> read;  // throws the reader's error type on bad input
  std::function<bool(const std::exception&)> expected;
  bool hdf5 = false;
  bool text = false;
  std::function<void(std::string&)> finish;  // after mutation (checkpoint re-footer)
};

template <class E>
bool is(const std::exception& e) {
  return dynamic_cast<const E*>(&e) != nullptr;
}

Target make_target(const std::string& name, const std::string& dir, bool anywhere) {
  Target t;
  GeneratorConfig g;
  g.val14_per_type = 1;
  g.seed = 7;
  g.threads = 1;
  if (name == "scenes") {
    t.seed_file = dir + "/seed_scenes.h5";
    std::vector<Scene> scenes = generate_split(g, Split::kVal14);
    scenes.resize(std::min<size_t>(scenes.size(), 4));
    write_dataset(t.seed_file, scenes);
    t.read = [](const std::string& p) {
      const DatasetReader r(p);
      (void)r.count_agent_types();
      (void)r.read_range(0, r.size());
    };
    t.expected = is<DatasetError>;
    t.hdf5 = true;
  } else if (name == "tokens") {
    t.seed_file = dir + "/seed_tokens.h5";
    KDisksOptions k;
    k.vocab_size = 64;
    save_vocabulary(t.seed_file, build_vocabulary(generate_split(g, Split::kVal14), k));
    t.read = [](const std::string& p) { (void)load_vocabulary(p); };
    t.expected = is<TokenError>;
    t.hdf5 = true;
  } else if (name == "checkpoint") {
    t.seed_file = dir + "/seed_checkpoint.pt";
    TokenModelOptions o;
    o.hidden = 16;
    o.heads = 2;
    o.blocks = 1;
    o.vocab_size = 16;
    TokenModel model(o);
    save_checkpoint(t.seed_file, model, nullptr, 3);
    t.read = [](const std::string& p) { (void)load_token_model(p); };
    t.expected = is<CheckpointError>;
    if (anywhere)
      t.finish = [](std::string& b) {
        // Recompute the footer's checksum over the mutated archive (its
        // magic and length stay as mutated): torch parses it.
        if (b.size() < 24) return;
        std::string refootered = b.substr(0, b.size() - 24);
        append_checkpoint_footer(&refootered);
        b.replace(b.size() - 8, 8, refootered, refootered.size() - 8, 8);
      };
  } else if (name == "config") {
    t.seed_file = dir + "/seed_config.yaml";
    write_bytes(t.seed_file, embedded_config("smoke"));
    t.read = [](const std::string& p) { (void)load_config(p, {}); };
    t.expected = is<config::ConfigError>;
    t.text = true;
  } else {
    throw std::invalid_argument("unknown --target '" + name + "' (scenes, tokens, checkpoint, config)");
  }
  return t;
}

}  // namespace

int main(int argc, char** argv) {
  std::string target_name, out_dir;
  long inputs = 200, timeout_ms = 5000;
  double seconds = 0.0;
  uint64_t seed = 1;
  bool anywhere = false;
  for (int i = 1; i < argc; ++i) {
    const std::string a = argv[i];
    auto value = [&]() -> std::string {
      if (i + 1 >= argc) throw std::invalid_argument(a + " needs a value");
      return argv[++i];
    };
    if (a == "--target") target_name = value();
    else if (a == "--inputs") inputs = std::stol(value());
    else if (a == "--seconds") seconds = std::stod(value());
    else if (a == "--seed") seed = std::stoull(value());
    else if (a == "--timeout-ms") timeout_ms = std::stol(value());
    else if (a == "--out") out_dir = value();
    else if (a == "--anywhere") anywhere = true;
    else {
      std::fprintf(stderr, "usage: awm_fuzz --target scenes|tokens|checkpoint|config [--inputs N] [--seconds S] "
                           "[--seed K] [--timeout-ms T] [--out DIR] [--anywhere]\n");
      return 2;
    }
  }
  H5Eset_auto2(H5E_DEFAULT, nullptr, nullptr);
  const std::string dir =
      out_dir.empty() ? (fs::temp_directory_path() / ("awm_fuzz_" + std::to_string(getpid()))).string() : out_dir;
  fs::create_directories(dir);
  const Target t = make_target(target_name, dir, anywhere);
  const std::string seed_bytes = read_bytes(t.seed_file);
  const Regions regions = t.hdf5 ? data_regions(t.seed_file) : Regions{};
  const std::string input = dir + "/input." + target_name;
  auto keep = [&](long n, const char* what, const std::string& bytes) {
    const std::string saved = fmt::format("{}/{}.{}.{}.bin", dir, what, target_name, n);
    write_bytes(saved, bytes);
    return saved;
  };

  // Each input is read in a forked child, so that a crash or a hang is
  // counted (and its input kept) and the run goes on.
  Rng rng(derive_seed(seed, std::hash<std::string>{}(target_name)));
  long accepted = 0, refused = 0, unclear = 0, crashes = 0, hangs = 0;
  const auto start = std::chrono::steady_clock::now();
  long n = 0;
  for (; seconds > 0.0 ? std::chrono::duration<double>(std::chrono::steady_clock::now() - start).count() < seconds
                       : n < inputs;
       ++n) {
    // A mutation can leave the bytes as they were (a run of zeros copied
    // over zeros); such an input would only count as accepted.
    std::string b = seed_bytes;
    for (int attempt = 0; attempt < 100 && b == seed_bytes; ++attempt) {
      if (t.text && rng.uniform() < 0.5)
        mutate_text(b, rng);
      else
        mutate(b, rng, t.hdf5 ? &regions : nullptr, anywhere);
    }
    if (t.finish) t.finish(b);
    write_bytes(input, b);
    std::fflush(nullptr);
    const pid_t child = fork();
    if (child == 0) {
      alarm(static_cast<unsigned>((timeout_ms + 999) / 1000));
      try {
        t.read(input);
        _exit(0);
      } catch (const std::exception& e) {
        const std::string what = e.what();
        if (t.expected(e) && what.find(input) != std::string::npos) _exit(1);
        std::fprintf(stderr, "awm_fuzz: input %ld: an error that does not name the file or is not the reader's own "
                             "(%s): %.300s\n", n, typeid(e).name(), what.c_str());
        _exit(2);
      }
    }
    int status = 0;
    waitpid(child, &status, 0);
    if (WIFEXITED(status) && WEXITSTATUS(status) == 0) {
      ++accepted;
    } else if (WIFEXITED(status) && WEXITSTATUS(status) == 1) {
      ++refused;
    } else if (WIFEXITED(status)) {
      ++unclear;
      std::fprintf(stderr, "  kept as %s\n", keep(n, "unclear", b).c_str());
    } else if (WIFSIGNALED(status) && WTERMSIG(status) == SIGALRM) {
      ++hangs;
      std::fprintf(stderr, "awm_fuzz: input %ld ran past %ld ms (a hang); kept as %s\n", n, timeout_ms,
                   keep(n, "hang", b).c_str());
    } else {
      ++crashes;
      std::fprintf(stderr, "awm_fuzz: input %ld crashed (%s); kept as %s\n", n,
                   WIFSIGNALED(status) ? strsignal(WTERMSIG(status)) : "?", keep(n, "crash", b).c_str());
    }
  }
  const double elapsed = std::chrono::duration<double>(std::chrono::steady_clock::now() - start).count();
  std::printf("awm_fuzz %-10s %-10s inputs %6ld  accepted %6ld  refused %6ld  unclear %3ld  crashes %3ld  hangs %3ld  "
              "%.1f s (%.0f/s)\n",
              target_name.c_str(), anywhere ? "anywhere" : "default", n, accepted, refused, unclear, crashes, hangs,
              elapsed, n / std::max(elapsed, 1e-9));
  if (out_dir.empty()) fs::remove_all(dir);
  return unclear + crashes + hangs > 0 ? 1 : 0;
}
