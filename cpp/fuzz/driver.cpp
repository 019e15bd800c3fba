// A small stand-in for libFuzzer's main, for compilers without -fsanitize=fuzzer (g++ in CI): it
// replays every corpus file through LLVMFuzzerTestOneInput, then runs seeded random mutations of
// them. Not coverage-guided; deterministic for a given seed and corpus.
//
//   fuzz_target [-runs=N] [-seed=S] [-max_len=L] [-artifact_prefix=P] FILE_OR_DIR...
//
// The flags mean what they mean to libFuzzer (others of its flags are ignored), so scripts/fuzz
// calls either the same way. When an input crashes (a sanitizer report, an abort, a signal) it is
// written to P + "crash-" + its FNV-1a hash before the process dies.
#include <fcntl.h>
#include <signal.h>
#include <unistd.h>

#include <algorithm>
#include <cstdint>
#include <cstdio>
#include <cstdlib>
#include <cstring>
#include <filesystem>
#include <fstream>
#include <iterator>
#include <random>
#include <string>
#include <vector>

#if defined(__has_include)
#if __has_include(<sanitizer/common_interface_defs.h>)
#include <sanitizer/common_interface_defs.h>
#define HS_HAVE_SANITIZER_INTERFACE 1
#endif
#endif

extern "C" int LLVMFuzzerTestOneInput(const std::uint8_t* data, std::size_t size);
extern "C" int LLVMFuzzerInitialize(int* argc, char*** argv) __attribute__((weak));

namespace {

using Bytes = std::vector<std::uint8_t>;

// The input being run and where a crash is written: read by the crash handlers.
const Bytes* g_current = nullptr;
char g_artifact[4096] = "";
volatile sig_atomic_t g_written = 0;

std::uint64_t Fnv1a(const Bytes& data) {
  std::uint64_t h = 14695981039346656037ull;
  for (std::uint8_t b : data) h = (h ^ b) * 1099511628211ull;
  return h;
}

// Async-signal-safe: only write(2) and friends, into a path prepared before the run.
void WriteCrash() {
  if (g_written || g_current == nullptr || g_artifact[0] == '\0') return;
  g_written = 1;
  const int fd = open(g_artifact, O_WRONLY | O_CREAT | O_TRUNC, 0644);
  if (fd < 0) return;
  std::size_t done = 0;
  while (done < g_current->size()) {
    const ssize_t w = write(fd, g_current->data() + done, g_current->size() - done);
    if (w <= 0) break;
    done += std::size_t(w);
  }
  close(fd);
  static const char kMsg[] = "driver: the crashing input is in ";
  (void)!write(2, kMsg, sizeof kMsg - 1);
  (void)!write(2, g_artifact, strlen(g_artifact));
  (void)!write(2, "\n", 1);
}

void OnSignal(int sig) {
  WriteCrash();
  signal(sig, SIG_DFL);
  raise(sig);
}

std::string g_prefix;

void Run(const Bytes& data) {
  g_current = &data;
  std::snprintf(g_artifact, sizeof g_artifact, "%scrash-%016llx", g_prefix.c_str(),
                static_cast<unsigned long long>(Fnv1a(data)));
  LLVMFuzzerTestOneInput(data.data(), data.size());
  g_current = nullptr;
}

Bytes ReadFile(const std::filesystem::path& path) {
  std::ifstream f(path, std::ios::binary);
  return Bytes(std::istreambuf_iterator<char>(f), std::istreambuf_iterator<char>());
}

// One random edit of `data` (libFuzzer's usual kinds), keeping it within max_len.
void Mutate(Bytes& data, const std::vector<Bytes>& corpus, std::mt19937_64& rng,
            std::size_t max_len) {
  auto below = [&](std::size_t n) { return n ? std::size_t(rng() % n) : 0; };
  // Bytes that the targets' readers treat specially (fuzz_input.hpp's tags, terminators).
  static const std::uint8_t kInteresting[] = {0x00, 0x01, 0x7f, 0x80, 0xc0, 0xdf, 0xe0, 0xe2,
                                              0xe3, 0xe5, 0xe7, 0xe9, 0xef, 0xf0, 0xfe, 0xff};
  switch (below(8)) {
    case 0:  // flip a bit
      if (!data.empty()) data[below(data.size())] ^= std::uint8_t(1u << below(8));
      break;
    case 1:  // a random byte
      if (!data.empty()) data[below(data.size())] = std::uint8_t(rng());
      break;
    case 2:  // an interesting byte
      if (!data.empty()) data[below(data.size())] = kInteresting[below(sizeof kInteresting)];
      break;
    case 3: {  // insert random bytes
      const std::size_t count = 1 + below(8);
      const std::size_t at = below(data.size() + 1);
      for (std::size_t k = 0; k < count; ++k) data.insert(data.begin() + at, std::uint8_t(rng()));
      break;
    }
    case 4: {  // erase a range
      if (data.empty()) break;
      const std::size_t at = below(data.size());
      const std::size_t count = 1 + below(std::min<std::size_t>(16, data.size() - at));
      data.erase(data.begin() + at, data.begin() + at + count);
      break;
    }
    case 5: {  // duplicate a range
      if (data.empty()) break;
      const std::size_t at = below(data.size());
      const std::size_t count = 1 + below(std::min<std::size_t>(32, data.size() - at));
      const Bytes copy(data.begin() + at, data.begin() + at + count);
      data.insert(data.begin() + below(data.size() + 1), copy.begin(), copy.end());
      break;
    }
    case 6: {  // splice in a range of another corpus input
      const Bytes& other = corpus[below(corpus.size())];
      if (other.empty()) break;
      const std::size_t at = below(other.size());
      const std::size_t count = 1 + below(std::min<std::size_t>(64, other.size() - at));
      const std::size_t to = below(data.size() + 1);
      data.insert(data.begin() + to, other.begin() + at, other.begin() + at + count);
      break;
    }
    default:  // truncate
      data.resize(below(data.size() + 1));
      break;
  }
  if (data.size() > max_len) data.resize(max_len);
}

bool Flag(const char* arg, const char* name, std::string* value) {
  const std::size_t len = std::strlen(name);
  if (std::strncmp(arg, name, len) != 0 || arg[len] != '=') return false;
  *value = arg + len + 1;
  return true;
}

}  // namespace

int main(int argc, char** argv) {
  long long runs = 0;
  std::uint64_t seed = 1;
  std::size_t max_len = 4096;
  std::vector<std::filesystem::path> inputs;
  for (int i = 1; i < argc; ++i) {
    std::string value;
    if (Flag(argv[i], "-runs", &value)) {
      runs = std::atoll(value.c_str());
    } else if (Flag(argv[i], "-seed", &value)) {
      seed = std::strtoull(value.c_str(), nullptr, 10);
    } else if (Flag(argv[i], "-max_len", &value)) {
      max_len = std::size_t(std::atoll(value.c_str()));
    } else if (Flag(argv[i], "-artifact_prefix", &value)) {
      g_prefix = value;
    } else if (argv[i][0] == '-') {
      // another libFuzzer flag: not this driver's business
    } else {
      inputs.emplace_back(argv[i]);
    }
  }
  if (LLVMFuzzerInitialize) LLVMFuzzerInitialize(&argc, &argv);
  for (int sig : {SIGABRT, SIGSEGV, SIGBUS, SIGFPE, SIGILL}) signal(sig, OnSignal);
#ifdef HS_HAVE_SANITIZER_INTERFACE
  __sanitizer_set_death_callback(WriteCrash);
#endif

  std::vector<std::filesystem::path> files;
  for (const auto& path : inputs) {
    if (std::filesystem::is_directory(path)) {
      for (const auto& entry : std::filesystem::directory_iterator(path)) {
        if (entry.is_regular_file()) files.push_back(entry.path());
      }
    } else if (std::filesystem::is_regular_file(path)) {
      files.push_back(path);
    } else {
      std::fprintf(stderr, "driver: no such file or folder: %s\n", path.c_str());
      return 2;
    }
  }
  std::sort(files.begin(), files.end());  // the same order everywhere, for reproducible runs
  std::vector<Bytes> corpus;
  for (const auto& file : files) {
    corpus.push_back(ReadFile(file));
    Run(corpus.back());
  }
  if (corpus.empty()) corpus.emplace_back();
  std::mt19937_64 rng(seed);
  for (long long r = 0; r < runs; ++r) {
    Bytes data = corpus[rng() % corpus.size()];
    const int edits = 1 + int(rng() % 4);
    for (int e = 0; e < edits; ++e) Mutate(data, corpus, rng, max_len);
    Run(data);
  }
  std::printf("driver: replayed %zu corpus files, ran %lld mutations (seed %llu): no crash\n",
              files.size(), runs, static_cast<unsigned long long>(seed));
  return 0;
}
