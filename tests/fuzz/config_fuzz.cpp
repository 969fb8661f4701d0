// The server's configuration (server/base/config.hpp): load_config on the
// input written to a file of this process's own under /tmp, and
// set_config_value with the key and value split from the input at its first
// '=' ("run.hold_s=2"; inputs without one test load_config alone).
//
// Checked: ConfigError is the only way either refuses (any other exception
// escapes: a finding), and load_config's names the file; validate() of a
// configuration that loaded, or took the value, throws nothing but
// ConfigError, and never for a run.* range (each key checked its own).
#include <unistd.h>

#include <cstdint>
#include <cstdio>
#include <cstdlib>
#include <filesystem>
#include <fstream>
#include <optional>
#include <string>
#include <string_view>

#include "server/base/config.hpp"
#include "tests/fuzz/check.hpp"

using namespace crowddrone::server;

namespace {

std::filesystem::path file;

// validate() may refuse a combination of keys (server.tls_cert without
// server.tls_key), which no single key can check; never a run.* range, which
// every run.* key's setter checks already.
void check_valid(const Config& c, const char* what) {
  try {
    validate(c);
  } catch (const ConfigError& e) {
    if (!std::string_view(e.what()).starts_with("run.")) return;
    std::fprintf(stderr, "%s\n", e.what());
    FUZZ_CHECK(false, what);
  }
}

}  // namespace

extern "C" int LLVMFuzzerInitialize(int*, char***) {
  file = std::filesystem::temp_directory_path() /
         ("crowddrone-fuzz-config-" + std::to_string(::getpid()) + ".json");
  std::atexit([] {
    std::error_code ec;
    std::filesystem::remove(file, ec);
  });
  return 0;
}

extern "C" int LLVMFuzzerTestOneInput(const std::uint8_t* data, std::size_t size) {
  const std::string input(reinterpret_cast<const char*>(data), size);
  {
    std::ofstream out(file, std::ios::binary | std::ios::trunc);
    out.write(input.data(), static_cast<std::streamsize>(input.size()));
  }
  std::optional<Config> loaded;
  try {
    loaded = load_config(file);
  } catch (const ConfigError& e) {
    FUZZ_CHECK(std::string_view(e.what()).starts_with(file.string() + ": "),
               "load_config: an error that does not name the file");
  }
  if (loaded) check_valid(*loaded, "load_config: a run.* range that validate() refuses");

  if (const auto eq = input.find('='); eq != std::string::npos) {
    Config c;
    bool took = false;
    try {
      set_config_value(c, input.substr(0, eq), input.substr(eq + 1));
      took = true;
    } catch (const ConfigError&) {
    }
    if (took) check_valid(c, "set_config_value: a run.* range that validate() refuses");
  }
  return 0;
}
