// The admin dashboard's server side: the page (/admin), its API
// (/api/admin/*) and its live view (/ws/admin, through the Listener).
//
// Everything it shows comes from what the process already publishes: the
// control loop's state (LiveRun::state(), the same immutable snapshot the
// workers get), the lobby's assignments, the worker sessions' WorkerInfo,
// the recruiting loop's counters, and the log itself: the run being flown is
// read back from the SQLite file as the store commits it (RunCursor), so the
// votes on the timeline and the metrics are those of the log, and the control
// loop does nothing for the dashboard beyond reading the hold flag. A clock of
// its own (base/clock.hpp) builds one live message 4 times a second and hands
// it to every dashboard.
//
// Controls are POSTs, each written to admin_actions (and, during a run, as an
// admin_<action> event of that run) with the time, what was asked, what it
// did and the dashboard's address.
#pragma once

#include <atomic>
#include <cstdint>
#include <deque>
#include <filesystem>
#include <functional>
#include <map>
#include <memory>
#include <mutex>
#include <nlohmann/json.hpp>
#include <optional>
#include <string>
#include <vector>

#include "server/admin/gate.hpp"
#include "server/admin/runs.hpp"
#include "server/base/clock.hpp"
#include "server/base/config.hpp"
#include "server/live/admin_feed.hpp"
#include "server/live/listener.hpp"
#include "server/live/live_run.hpp"
#include "server/live/router.hpp"
#include "server/mturk/recruiter.hpp"
#include "server/store/log_reader.hpp"
#include "server/study/lobby.hpp"

namespace crowddrone::server::admin {

/// What the dashboard watches and steers: the serve command's objects, the
/// listener's few calls as functions (so that tests need no sockets).
struct Sources {
  Sources(const Config& c, LiveRun& r, Store& s, study::Lobby* l = nullptr)
      : config(c), run(r), store(s), lobby(l) {}
  const Config& config;
  LiveRun& run;
  Store& store;
  study::Lobby* lobby = nullptr;  ///< null in the demo
  std::function<std::vector<WorkerInfo>()> workers;
  std::function<int(agg::MemberId, const std::string&)> kick_member;  ///< demo kicks
  std::function<void(const std::string&)> ban_name;                   ///< demo bans
  std::function<void(std::shared_ptr<const std::string>)> publish;    ///< to every dashboard
  std::function<std::size_t()> viewers;
  /// Dashboards connected: with none, the clock reads and sends nothing
  /// (empty: always as if one were).
  std::function<std::size_t()> dashboards;
  std::function<std::optional<mturk::Recruiter::Stats>()> recruit;  ///< empty: not recruiting
  /// A scenario by name, loaded once and kept for the process's life. Throws.
  std::function<const sim::Scenario&(const std::string&)> scenario;
  std::filesystem::path static_dir, config_dir;
};

/// The most of the current run's rows the dashboard keeps (a day-long demo
/// run must not grow without end): past them, see Dashboard::trim().
struct Keep {
  std::size_t votes = 500000;    ///< and as many decisions
  std::size_t samples = 180000;  ///< an hour at 50 Hz
};

class Dashboard final : public AdminFeed {
 public:
  static constexpr double window_s = 60;  ///< the live timeline's span
  static constexpr std::size_t max_crowd_rows = 500;
  static constexpr int trail_stride = 10;  ///< every 10th sample (5 Hz at 50 Hz)

  Dashboard(Sources sources, std::string token, Gate::Limits limits = {}, Keep keep = {});
  ~Dashboard() override;
  Dashboard(const Dashboard&) = delete;
  Dashboard& operator=(const Dashboard&) = delete;

  /// Starts the clock: tick() every 250 ms until stop().
  void start();
  void stop();

  /// /admin and /api/admin/* (Router::set_admin).
  HttpResponse handle(const HttpRequest& request);

  AdminAuth authorize(std::string_view token, const std::string& address) override;
  std::shared_ptr<const std::string> hello() override;

  /// One step of the clock: reads what the log has new, builds the live
  /// message, publishes it and returns it; null while no dashboard is
  /// connected (then nothing is read: the first hello catches up).
  std::shared_ptr<const std::string> tick();

  std::uint64_t auth_failures() const { return gate_.failures(); }

 private:
  struct Control {
    int status = 200;
    nlohmann::json body;
  };
  HttpResponse page(const HttpRequest& request);
  HttpResponse api(const HttpRequest& request, std::string_view route);
  Control control(std::string_view action, const nlohmann::json& body);
  void log_action(std::string_view action, const nlohmann::json& asked, const Control& answer,
                  const LiveState& st, double run_t, const std::string& address);
  std::optional<std::string> check_plan_run(const nlohmann::json& run, study::PlanRun& out);
  std::optional<std::string> check_scenario(const std::string& name);

  // Under mutex_.
  void follow(const LiveState& st);
  void trim(double t_now);
  nlohmann::json live_json(const LiveState& st, bool whole);
  nlohmann::json crowd_json(const LiveState& st, const std::vector<WorkerInfo>& infos);
  nlohmann::json lobby_json() const;

  Sources src_;
  Gate gate_;
  RunCatalog catalog_;
  const int bots_;
  const Keep keep_;

  mutable std::mutex mutex_;
  std::uint64_t seq_ = 0;
  std::int64_t following_ = -1;            // the run whose rows are read
  std::optional<sqlite::Connection> log_;  // read-only, on the store's file
  StoredRun rows_;                         // that run's rows so far
  RunCursor cursor_;
  std::size_t votes_sent_ = 0, decisions_sent_ = 0, samples_sent_ = 0;
  bool scenario_sent_ = false;
  std::map<agg::MemberId, sim::VoteRecord> last_vote_;
  std::deque<std::pair<double, std::optional<agg::MemberId>>> leaders_;  // where it changed
  nlohmann::json metrics_;
  double metrics_at_ = -1;  // the run time they were computed at
  std::string log_error_;
  bool trimmed_ = false;  // the run's early rows were let go
  bool idle_ = true;      // no dashboard at the last tick: rows_ is behind the log

  Clock clock_;  // last: stopped first, while what tick() reads is still there
};

}  // namespace crowddrone::server::admin
