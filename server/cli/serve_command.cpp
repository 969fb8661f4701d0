// `crowddrone serve`: the live server. The configuration comes from
// config/crowddrone.json, then --config FILE, then the flags.
#include <sys/resource.h>

#include <iostream>
#include <nlohmann/json.hpp>

#include "server/cli/cli.hpp"
#include "server/live/config.hpp"
#include "server/live/listener.hpp"
#include "server/live/live_run.hpp"
#include "server/live/log.hpp"
#include "server/live/protocol.hpp"
#include "server/live/router.hpp"
#include "server/live/video.hpp"
#include "server/store/store.hpp"

namespace crowddrone::server {

namespace {

constexpr OptionSpec serve_options[] = {
    {"config", "FILE", "a configuration file over config/crowddrone.json"},
    {"set", "KEY=VALUE",
     "set any configuration key, e.g. --set video.fps=15 (repeatable: use "
     "commas, KEY=V,KEY=V)"},
    {"port", "N", "server.port (0 picks a free one)"},
    {"bind", "ADDRESS", "server.bind (0.0.0.0 to serve other machines)"},
    {"threads", "N", "server.threads"},
    {"db", "FILE", "database"},
    {"scenario", "S", "run.scenario"},
    {"aggregator", "A", "run.aggregator"},
    {"bots", "SPEC", "run.bots: simulated members flying along, e.g. optimal:3"},
    {"seed", "N", "run.seed"},
    {"static-dir", "DIR", "server.static_dir"},
    {"log-level", "LEVEL", "server.log_level: trace, debug, info (default), warn, error, off"},
    {"config-dir", "DIR", "where crowddrone.json and scenarios/ are"},
    {"help", "", "this text"},
};

}  // namespace

int serve_command(std::span<const std::string> args) {
  const Options opts(args, serve_options);
  if (opts.has("help")) {
    std::cout << "Usage: crowddrone serve [--config FILE] [--port N] [--db FILE] [--bots SPEC] "
                 "...\nServes the worker page, the camera stream and the WebSocket, flies the "
                 "drone by the crowd's votes\nand logs every vote and movement to SQLite. "
                 "SIGINT or SIGTERM stops it after flushing the log.\n\n"
              << describe(serve_options);
    return 0;
  }
  const std::filesystem::path cdir = config_dir(opts);
  Config config;
  try {
    config = load_config(cdir / "crowddrone.json");
    if (auto file = opts.get("config")) config = load_config(*file, config);
    const std::pair<const char*, const char*> flags[] = {{"port", "server.port"},
                                                         {"bind", "server.bind"},
                                                         {"threads", "server.threads"},
                                                         {"db", "database"},
                                                         {"scenario", "run.scenario"},
                                                         {"aggregator", "run.aggregator"},
                                                         {"bots", "run.bots"},
                                                         {"seed", "run.seed"},
                                                         {"static-dir", "server.static_dir"},
                                                         {"log-level", "server.log_level"}};
    for (const auto& [flag, key] : flags)
      if (auto v = opts.get(flag)) set_config_value(config, key, *v);
    if (auto sets = opts.get("set")) {
      std::size_t pos = 0;
      while (pos < sets->size()) {
        const std::size_t comma = std::min(sets->find(',', pos), sets->size());
        const std::string item = sets->substr(pos, comma - pos);
        const std::size_t eq = item.find('=');
        if (eq == std::string::npos)
          throw ConfigError("--set: expected KEY=VALUE, got '" + item + "'");
        set_config_value(config, item.substr(0, eq), item.substr(eq + 1));
        pos = comma + 1;
      }
    }
    validate(config);
  } catch (const ConfigError& e) {
    std::cerr << "crowddrone serve: " << e.what() << "\n";
    return 2;
  } catch (const std::invalid_argument& e) {
    std::cerr << "crowddrone serve: " << e.what() << "\n";
    return 2;
  }
  std::filesystem::path static_dir = config.server.static_dir;
  if (static_dir.is_relative() && !std::filesystem::exists(static_dir))
    static_dir = cdir.parent_path() / static_dir;  // the project's static/ next to config/

  sim::Scenario scenario;
  std::unique_ptr<Store> store;
  try {
    scenario = sim::find_scenario(config.run.scenario, cdir);
    store = std::make_unique<Store>(config.database);
  } catch (const std::exception& e) {
    std::cerr << "crowddrone serve: " << e.what() << "\n";
    return 1;
  }

  set_log_level(config.server.log_level);
  // Thousands of workers and viewers need as many descriptors: take the hard
  // limit, and never admit more connections than it leaves room for (the
  // store, the listener and the refusals need some too).
  constexpr rlim_t reserve = 64;
  rlimit files{};
  if (getrlimit(RLIMIT_NOFILE, &files) == 0 && files.rlim_cur < files.rlim_max) {
    files.rlim_cur = files.rlim_max;
    setrlimit(RLIMIT_NOFILE, &files);
  }
  getrlimit(RLIMIT_NOFILE, &files);
  if (files.rlim_cur < static_cast<rlim_t>(config.server.max_connections) + reserve) {
    const auto room = files.rlim_cur > 2 * reserve ? files.rlim_cur - reserve : files.rlim_cur / 2;
    log().warn("only {} file descriptors: server.max_connections lowered from {} to {}",
               files.rlim_cur, config.server.max_connections, room);
    config.server.max_connections = static_cast<int>(room);
  }

  ServerCounters counters;
  FrameHub frames;
  LiveRun run(config, scenario, store.get());
  VideoPipeline video(config, run, frames);
  const Router router(
      static_dir,
      [&] {
        const LiveRun::Stats rs = run.stats();
        const StoreStats ss = store->stats();
        // "degraded" while the store cannot write, and for good once a row is lost.
        const bool degraded = ss.degraded || ss.rows_dropped > 0;
        const nlohmann::ordered_json j = {
            {"status", degraded ? "degraded" : "ok"},
            {"run", run.run_id()},
            {"t", run.time_s()},
            {"scenario", scenario.name},
            {"aggregator", config.run.aggregator},
            {"connections", counters.connections.load()},
            {"workers", counters.ws_sessions.load()},
            {"members", {{"connected", rs.humans_connected}, {"tracked", rs.members_tracked}}},
            {"viewers", frames.viewers()},
            {"votes", {{"accepted", rs.votes_accepted}, {"rejected", rs.votes_rejected}}},
            {"latency_us",
             {{"p50", rs.latency_p50_us},
              {"p99", rs.latency_p99_us},
              {"samples", rs.latency_samples}}},
            {"control_loop", {{"steps", rs.steps}, {"late_steps", rs.late_steps}}},
            {"video",
             {{"frames", frames.frames()},
              {"last_frame_ms", video.last_frame_ms()},
              {"sent", counters.frames_sent.load()},
              {"skipped", counters.frames_skipped.load()},
              {"error", video.error()}}},
            {"store",
             {{"degraded", ss.degraded},
              {"error_now", ss.error_now},
              {"rows_queued", ss.rows_queued},
              {"rows_written", ss.rows_written},
              {"rows_dropped", ss.rows_dropped},
              {"rows_lost", ss.rows_lost},
              {"files_recreated", ss.files_recreated},
              {"pending", ss.pending},
              {"failed_commits", ss.failed_commits},
              {"last_error", ss.last_error}}},
            {"bad_messages", counters.bad_messages.load()},
            {"oversized_frames", counters.oversized.load()},
            {"timeouts", counters.timeouts.load()},
            {"refused", counters.refused.load()},
            {"accept_errors", counters.accept_errors.load()},
            {"replies_dropped", counters.replies_dropped.load()}};
        return j.dump();
      },
      [&] { return protocol::StateEncoder(run.state()->shared).encode(std::nullopt); });

  std::unique_ptr<Listener> http;
  try {
    http = std::make_unique<Listener>(config, run, frames, router, counters);
  } catch (const std::exception& e) {
    std::cerr << "crowddrone serve: " << e.what() << "\n";
    return 1;
  }
  const std::string host = config.server.bind == "0.0.0.0" ? "127.0.0.1" : config.server.bind;
  std::cout << "CrowdDrone: " << scenario.name << " with " << config.run.aggregator
            << (config.run.bots.empty() ? "" : ", bots " + config.run.bots) << ", logging to "
            << config.database << " (run " << run.run_id() << ")\n"
            << "Open http://" << host << ":" << http->port() << "/ (Ctrl-C stops)\n"
            << std::flush;
  log().info(
      "serving {} with {} on {}:{} (run {}, database {}, {} io threads, limit {} connections)",
      scenario.name, config.run.aggregator, config.server.bind, http->port(), run.run_id(),
      config.database, config.server.threads, config.server.max_connections);
  http->run(/*handle_signals=*/true);

  video.stop();
  run.stop();
  const bool flushed = store->flush();
  const StoreStats ss = store->stats();
  const bool clean = flushed && ss.rows_dropped == 0;
  (clean
       ? log().info("serve: stopped; {} rows logged, {} dropped", ss.rows_written, ss.rows_dropped)
       : log().error("serve: stopped; {} rows logged, {} dropped{}", ss.rows_written,
                     ss.rows_dropped,
                     flushed ? "" : ", some rows could not be written: " + ss.last_error));
  log().flush();
  return clean ? 0 : 1;
}

}  // namespace crowddrone::server
