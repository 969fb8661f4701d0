// The server's configuration: every default in config/crowddrone.json, a
// --config file over it, and command-line flags over both. A bad value is an
// error naming its key ("run.hold_s: expected a number > 0").
#pragma once

#include <filesystem>
#include <stdexcept>
#include <string>

#include "aggregators/aggregator.hpp"
#include "server/mturk/settings.hpp"
#include "server/study/settings.hpp"
#include "sim/arena.hpp"

namespace crowddrone::server {

struct ConfigError : std::runtime_error {
  using std::runtime_error::runtime_error;
};

struct Config {
  struct Server {
    std::string bind = "127.0.0.1";
    int port = 8080;  ///< 0 picks a free port (tests)
    int threads = 2;  ///< io_context threads
    std::string static_dir = "static";
    int max_connections = 3000;     ///< beyond it new clients get 503
    double request_timeout_s = 10;  ///< for a request's header and body
    int max_request_body_bytes = 8192;
    int max_ws_frame_bytes = 4096;  ///< a larger frame closes with 1009
    double state_hz = 10;
    std::string log_level = "info";  ///< trace, debug, info, warn, error, critical, off
  } server;
  std::string database = "crowddrone.db";
  /// The run: the aggregator's parameters and the arena's settings are the
  /// very types the aggregators and the simulator take (run.window_s is
  /// params.window_s, run.hold_s is arena.hold_s, run.seed is arena.seed), and
  /// their ranges are checked by agg::validate and sim::validate alone.
  struct Run {
    std::string scenario = "figure-of-eight";
    std::string aggregator = "borda";
    agg::Params params;
    sim::ArenaConfig arena;
    std::string bots;  ///< a crowd spec of in-process simulated members
  } run;
  struct Video {
    int width = 640, height = 480;
    double fov_deg = 90;
    double fps = 30;
    int jpeg_quality = 80;
  } video;
  study::Settings study;  ///< serve --study
  mturk::Settings mturk;  ///< `hits` and serve --study --recruit
  struct Admin {
    std::string token;  ///< bearer token of /api/admin/*; empty: a random one per start
  } admin;
  struct Limits {
    double votes_per_s = 10;  ///< per worker, sustained
    int vote_burst = 10;      ///< per worker, at once
  } limits;
};

/// Reads a configuration file over `base`: keys it names replace base's; an
/// unknown key, a wrong type or a value out of range throws ConfigError
/// naming the file and the key.
Config load_config(const std::filesystem::path& file, const Config& base = {});

/// Sets one key ("run.aggregator", "server.port") from text, as a flag does.
void set_config_value(Config& config, const std::string& key, const std::string& value);

/// Checks every value's range; throws ConfigError naming the first bad key.
void validate(const Config& config);

}  // namespace crowddrone::server
