// `crowddrone serve`: the live server. The configuration comes from
// config/crowddrone.json, then --config FILE, then the flags.
#include <sys/resource.h>

#include <algorithm>
#include <csignal>

#include <deque>
#include <iostream>
#include <map>
#include <thread>

#include "server/admin/dashboard.hpp"
#include "server/cli/cli.hpp"
#include "server/cli/health.hpp"
#include "server/live/config.hpp"
#include "server/live/listener.hpp"
#include "server/live/live_run.hpp"
#include "server/live/log.hpp"
#include "server/live/protocol.hpp"
#include "server/live/router.hpp"
#include "server/live/video.hpp"
#include "server/mturk/client.hpp"
#include "server/mturk/credentials.hpp"
#include "server/mturk/hit_watch.hpp"
#include "server/mturk/recruiter.hpp"
#include "server/store/mturk_log.hpp"
#include "server/store/store.hpp"
#include "server/store/study_log.hpp"
#include "server/study/lobby.hpp"
#include "server/study/token.hpp"

namespace crowddrone::server {

namespace {

// --set KEY=V,KEY=V: a comma starts a new item only where KEY= follows, so a
// value may hold commas (study.plan=a:b:1,a:c:1).
std::vector<std::string> split_sets(const std::string& text) {
  std::vector<std::string> items;
  std::size_t pos = 0;
  while (pos <= text.size()) {
    const std::size_t comma = std::min(text.find(',', pos), text.size());
    std::string item = text.substr(pos, comma - pos);
    const std::size_t eq = item.find('=');
    const bool starts_key = eq != std::string::npos && item.find(':') > eq;
    if (!items.empty() && !starts_key)
      items.back() += "," + item;
    else
      items.push_back(std::move(item));
    pos = comma + 1;
  }
  return items;
}

// The scenarios of the process: loaded once, on first use (the plan's at
// start; one the dashboard adds to the plan later), kept at stable addresses
// for as long as the LiveRun that flies them.
class ScenarioShelf {
 public:
  explicit ScenarioShelf(std::filesystem::path config_dir) : dir_(std::move(config_dir)) {}
  const sim::Scenario& get(const std::string& name) {
    std::lock_guard lock(mutex_);
    auto it = by_name_.find(name);
    if (it == by_name_.end())
      it = by_name_.emplace(name, &loaded_.emplace_back(sim::find_scenario(name, dir_))).first;
    return *it->second;
  }

 private:
  std::filesystem::path dir_;
  std::mutex mutex_;
  std::deque<sim::Scenario> loaded_;  // stable addresses
  std::map<std::string, const sim::Scenario*> by_name_;
};

// The lobby's view of the HITs the watch read: counted when MTurk's counts
// came, or are read on `counted_on` (the client's endpoint; "" without one).
std::vector<study::StudyHit> study_hits(const std::vector<mturk::WatchedHit>& hits,
                                        const std::string& counted_on) {
  std::vector<study::StudyHit> out;
  out.reserve(hits.size());
  for (const mturk::WatchedHit& h : hits) {
    study::StudyHit s{h.hit, h.open_until,
                      h.counts.has_value() || (!counted_on.empty() && h.endpoint == counted_on),
                      std::nullopt, std::nullopt};
    if (h.counts) {
      s.pending = h.counts->pending;
      s.completed = h.counts->completed;
    }
    out.push_back(std::move(s));
  }
  return out;
}

// The lobby flies the plan's runs on the live control loop.
class LiveRunControl final : public study::RunControl {
 public:
  LiveRunControl(LiveRun& run, ScenarioShelf& scenarios) : run_(run), scenarios_(scenarios) {}
  std::int64_t begin(const study::PlanRun& r, const std::string& ending) override {
    return run_.begin(scenarios_.get(r.scenario), r.aggregator, ending);
  }
  void end(const std::string& outcome) override { run_.end(outcome); }
  double elapsed_s() const override { return run_.time_s(); }
  bool finished() const override { return run_.finished(); }
  agg::MemberId member_of(const std::string& worker) override { return run_.member_of(worker); }

 private:
  LiveRun& run_;
  ScenarioShelf& scenarios_;
};

constexpr OptionSpec serve_options[] = {
    {"config", "FILE", "a configuration file over config/crowddrone.json"},
    {"set", "KEY=VALUE",
     "set any configuration key, e.g. --set video.fps=15 (repeatable, or "
     "KEY=V,KEY=V)"},
    {"port", "N", "server.port (0 picks a free one)"},
    {"bind", "ADDRESS", "server.bind (0.0.0.0 to serve other machines)"},
    {"threads", "N", "server.threads"},
    {"db", "FILE", "database"},
    {"scenario", "S", "run.scenario"},
    {"aggregator", "A", "run.aggregator"},
    {"bots", "SPEC", "run.bots: simulated members flying along, e.g. optimal:3"},
    {"study", "", "study.enabled: run a study (lobby, calls, the plan, pay) instead of the demo"},
    {"plan", "SPEC", "study.plan: the runs, e.g. figure-of-eight:mob:90,figure-of-eight:borda:90"},
    {"recruit", "",
     "with --study: keep study.lobby_target workers waiting by posting HITs on MTurk "
     "(mturk.*; the sandbox unless mturk.live)"},
    {"yes", "", "with --recruit and mturk.live: post on production without asking"},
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
                                                         {"log-level", "server.log_level"},
                                                         {"plan", "study.plan"}};
    for (const auto& [flag, key] : flags)
      if (auto v = opts.get(flag)) set_config_value(config, key, *v);
    if (opts.has("study")) config.study.enabled = true;
    if (auto sets = opts.get("set")) {
      for (const std::string& item : split_sets(*sets)) {
        const std::size_t eq = item.find('=');
        if (eq == std::string::npos)
          throw ConfigError("--set: expected KEY=VALUE, got '" + item + "'");
        set_config_value(config, item.substr(0, eq), item.substr(eq + 1));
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

  // A study flies its plan's scenarios; the demo, run.scenario.
  const bool studying = config.study.enabled;
  if (studying && config.study.plan.empty())
    config.study.plan.push_back({config.run.scenario, config.run.aggregator, 120});
  ScenarioShelf scenarios(cdir);
  std::unique_ptr<Store> store;
  std::vector<std::size_t> order;
  try {
    std::vector<std::string> names = {config.run.scenario};
    if (studying) {
      order =
          study::plan_order(config.study.plan.size(), config.study.shuffle, config.run.arena.seed);
      names.clear();
      for (std::size_t i : order) names.push_back(config.study.plan[i].scenario);
    }
    for (const std::string& name : names) scenarios.get(name);  // every one loads, or a clear error
    store = std::make_unique<Store>(config.database);
  } catch (const std::exception& e) {
    std::cerr << "crowddrone serve: " << e.what() << "\n";
    return 1;
  }
  const sim::Scenario& scenario =
      scenarios.get(studying ? config.study.plan[order.front()].scenario : config.run.scenario);

  set_log_level(config.server.log_level);
  // A file grown past RLIMIT_FSIZE is a failed write (EFBIG) the store
  // reports, as on a full disk, not the end of the process; a client gone
  // mid-write is an error on its socket, not SIGPIPE.
  std::signal(SIGXFSZ, SIG_IGN);
  std::signal(SIGPIPE, SIG_IGN);
  // SIGHUP reloads the certificate while serving (the listener's signal
  // set); before and after, it must not end the process mid-start or
  // mid-flush (a certbot hook at the wrong moment).
  std::signal(SIGHUP, SIG_IGN);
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
  LiveRun run(config, scenario, store.get(), /*start=*/!studying);
  VideoPipeline video(config, run, frames);

  // The study: the lobby, its secret (kept in the database unless configured),
  // the assignments of an earlier start, and its clock.
  std::unique_ptr<LiveRunControl> control;
  std::unique_ptr<study::Lobby> lobby;
  std::vector<StoredHit> stored_hits;  // the database's HITs at start, read once
  const std::string admin_token = config.admin.token.empty() ? random_hex(16) : config.admin.token;
  if (studying) {
    try {
      const std::string secret =
          config.study.secret.empty() ? store->secret("study_secret") : config.study.secret;
      control = std::make_unique<LiveRunControl>(run, scenarios);
      const int bots =
          config.run.bots.empty() ? 0 : static_cast<int>(sim::parse_crowd(config.run.bots).size());
      lobby =
          std::make_unique<study::Lobby>(config.study, secret, store.get(), *control, bots, order);
      lobby->restore(load_assignments(config.database), load_bans(config.database),
                     study::unix_now());
      // The database's HITs at once (without counts until the watch's first wake).
      stored_hits = load_hits(config.database);
      lobby->set_hits(
          study_hits(mturk::open_hits(stored_hits, config.mturk.duration_s, study::unix_now()), ""),
          0, study::unix_now());
    } catch (const std::exception& e) {
      std::cerr << "crowddrone serve: " << e.what() << "\n";
      return 1;
    }
  }
  // The recruiting loop (--recruit), made once the listener is, on its
  // io_context; reset before the listener is destroyed (below).
  std::unique_ptr<mturk::Client> mturk_client;
  std::unique_ptr<mturk::Recruiter> recruiter;
  std::unique_ptr<mturk::HitWatch> hit_watch;
  std::unique_ptr<Listener> http;
  std::unique_ptr<admin::Dashboard> dashboard;  // goes before the listener
  Router router(
      static_dir,
      [&] {
        return health_json({config, run, *store, frames, video, counters, studying, http.get(),
                            dashboard.get(), lobby.get(), recruiter.get()});
      },
      [&] { return protocol::encode(run.state()->shared); });

  try {
    http = std::make_unique<Listener>(config, run, frames, router, counters, lobby.get());
    if (opts.has("recruit")) {
      if (!lobby) throw ConfigError("--recruit needs --study");
      if (config.study.lobby_target <= 0)
        throw ConfigError("--recruit needs study.lobby_target > 0 (workers to keep waiting)");
      if (!config.mturk.url.starts_with("https://"))
        throw ConfigError("--recruit needs mturk.url, the study page's public https:// URL");
      if (config.mturk.live && !opts.has("yes"))
        throw ConfigError("mturk.live posts real HITs with real money: add --yes to go ahead");
    }
    if (lobby) {
      // MTurk's client: needed to recruit; otherwise, when credentials are
      // there, only to read the HITs' counts the lobby checks arrivals against.
      std::string url = config.mturk.endpoint;
      if (url.empty()) url = config.mturk.live ? mturk::live_endpoint : mturk::sandbox_endpoint;
      std::optional<std::string> profile;
      if (!config.mturk.profile.empty()) profile = config.mturk.profile;
      std::optional<mturk::Credentials> credentials;
      try {
        credentials = mturk::find_credentials(profile).credentials;
      } catch (const mturk::CredentialsError& e) {
        if (opts.has("recruit")) throw;
        log().info(
            "study: no MTurk credentials ({}): visits are checked against the database's "
            "HITs, not against MTurk's counts",
            e.what());
      }
      if (credentials) {
        mturk::ClientConfig cc{mturk::parse_endpoint(url), *credentials, {}, 30};
        mturk_client =
            std::make_unique<mturk::Client>(http->executor(), std::move(cc), store.get());
        // Its HITs' arrivals wait for MTurk's counts from now on.
        lobby->set_hits(
            study_hits(mturk::open_hits(stored_hits, config.mturk.duration_s, study::unix_now()),
                       mturk_client->endpoint().url),
            0, study::unix_now());
      }
      hit_watch = std::make_unique<mturk::HitWatch>(
          mturk_client.get(), config.database, config.mturk.duration_s, config.mturk.poll_s,
          [&lobby](const std::vector<mturk::WatchedHit>& hits, double began) {
            lobby->set_hits(study_hits(hits, ""), began, study::unix_now());
          },
          log());
      hit_watch->start(http->executor());
    }
    if (opts.has("recruit")) {
      recruiter = std::make_unique<mturk::Recruiter>(
          *mturk_client, store.get(), config.mturk, config.study.lobby_target,
          config.study.base_reward_usd,
          [&lobby] {
            const study::Lobby::Stats ls = lobby->stats();
            return mturk::LobbyGauge{lobby->confirmed_waiting(), ls.flight != "idle"};
          },
          log(), stored_hits);
      recruiter->on_posted([&lobby, duration = config.mturk.duration_s](const mturk::Hit& h) {
        lobby->set_hits({{h.id, h.expires_at + duration, true, std::nullopt, std::nullopt}}, 0,
                        study::unix_now());
      });
      recruiter->start(http->executor());
      log().info("recruit: keeping {} workers waiting (+{}) with HITs on {}",
                 config.study.lobby_target, config.mturk.margin, mturk_client->endpoint().url);
    }
    // The dashboard: /admin, /api/admin/* and /ws/admin.
    admin::Sources sources(config, run, *store, lobby.get());
    sources.workers = [&] { return http->workers(); };
    sources.kick_member = [&](agg::MemberId m, const std::string& why) {
      return http->kick(m, why);
    };
    sources.ban_name = [&](const std::string& name) {
      http->ban_name(name);
      http->kick_name(name, "You have been removed by the operator.");
    };
    sources.publish = [&](const std::shared_ptr<const std::string>& m) { http->publish_admin(m); };
    sources.viewers = [&] { return frames.viewers(); };
    sources.dashboards = [&] { return http->admins(); };
    if (recruiter)
      sources.recruit = [&]() -> std::optional<mturk::Recruiter::Stats> {
        return recruiter ? std::optional(recruiter->stats()) : std::nullopt;
      };
    sources.scenario = [&](const std::string& name) -> const sim::Scenario& {
      return scenarios.get(name);
    };
    sources.static_dir = static_dir;
    sources.config_dir = cdir;
    dashboard = std::make_unique<admin::Dashboard>(std::move(sources), admin_token);
    router.set_admin([&](const HttpRequest& req) { return dashboard->handle(req); });
    http->set_admin(dashboard.get());
    dashboard->start();
  } catch (const std::exception& e) {
    std::cerr << "crowddrone serve: " << e.what() << "\n";
    return 1;
  }
  const std::string host = config.server.bind == "0.0.0.0" ? "127.0.0.1" : config.server.bind;
  const std::string scheme = http->tls() ? "https://" : "http://";
  if (studying)
    std::cout << "CrowdDrone study: " << config.study.plan.size() << " runs in the plan"
              << (config.run.bots.empty() ? "" : ", bots " + config.run.bots) << ", logging to "
              << config.database << "\n";
  else
    std::cout << "CrowdDrone: " << scenario.name << " with " << config.run.aggregator
              << (config.run.bots.empty() ? "" : ", bots " + config.run.bots) << ", logging to "
              << config.database << " (run " << run.run_id() << ")\n";
  // As Jupyter does: the dashboard's URL with its token, on a line of its own.
  std::cout << "Admin: " << scheme << host << ":" << http->port() << "/admin?token=" << admin_token
            << "\n";
  if (http->redirect_port() != 0)
    std::cout << "Redirecting http://" << host << ":" << http->redirect_port() << " to HTTPS\n";
  std::cout << "Open " << scheme << host << ":" << http->port() << "/ (Ctrl-C stops)\n"
            << std::flush;
  // The lobby's clock: timeouts, calls, the plan's runs.
  std::jthread ticker;
  if (lobby)
    ticker = std::jthread([&](const std::stop_token& stop) {
      while (!stop.stop_requested()) {
        try {
          lobby->tick(study::unix_now());
        } catch (const std::exception& e) {  // never out of the thread (std::terminate)
          log().error("study: the lobby's clock failed: {}", e.what());
        }
        std::this_thread::sleep_for(std::chrono::milliseconds(100));
      }
    });
  const std::string what = studying
                               ? "a study of " + std::to_string(config.study.plan.size()) + " runs"
                               : scenario.name + " with " + config.run.aggregator;
  log().info("serving {} on {}:{} (run {}, database {}, {} io threads, limit {} connections)", what,
             config.server.bind, http->port(), run.run_id(), config.database, config.server.threads,
             config.server.max_connections);
  http->run(/*handle_signals=*/true);
  std::signal(SIGHUP, SIG_IGN);
  dashboard->stop();
  // The loop's coroutine is suspended in the stopped io_context; the recruiter
  // goes while the io_context still exists (its destruction frees the coroutine).
  recruiter.reset();
  hit_watch.reset();
  mturk_client.reset();

  if (ticker.joinable()) {
    ticker.request_stop();
    ticker.join();
    lobby->checkpoint(study::unix_now());  // who was here until now
  }
  video.stop();
  run.stop();
  // close(), not flush(): the rows a full disk still holds back are given up
  // and counted, so these counts are final (after a failed flush they were
  // only pending, and this line said "0 dropped").
  const StoreStats ss = store->close();
  const bool clean = ss.rows_dropped == 0;
  (clean
       ? log().info("serve: stopped; {} rows logged, {} dropped", ss.rows_written, ss.rows_dropped)
       : log().error("serve: stopped; {} rows logged, {} dropped: {}", ss.rows_written,
                     ss.rows_dropped, describe_drops(ss)));
  log().flush();
  return clean ? 0 : 1;
}

}  // namespace crowddrone::server
