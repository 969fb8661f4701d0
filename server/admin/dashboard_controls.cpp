// The dashboard's controls (dashboard.hpp): each POST /api/admin/<action>
// checked against its shape, carried out, and logged (admin_actions and the
// run's events).
#include <algorithm>
#include <optional>
#include <string>
#include <vector>

#include "server/admin/dashboard.hpp"
#include "server/admin/dashboard_util.hpp"
#include "server/base/log.hpp"
#include "server/study/phases.hpp"

namespace crowddrone::server::admin {

using nlohmann::json;
using namespace detail;

namespace {

// A string field of a control's body: nullopt when absent or not a string.
std::optional<std::string> text_field(const json& body, const char* key) {
  const auto it = body.find(key);
  if (it == body.end() || !it->is_string()) return std::nullopt;
  return it->get<std::string>();
}

enum class Kind { boolean, string, integer, array };

// The fields each control takes, with their types: anything else is a 400,
// so that a misspelt field ("release_loby") is never silently ignored.
struct Field {
  std::string_view key;
  Kind kind;
};
struct Shape {
  std::string_view action;
  std::vector<Field> fields;
};
const std::vector<Shape>& shapes() {
  static const std::vector<Shape> all = {
      {"call", {}},
      {"start", {{"scenario", Kind::string}, {"aggregator", Kind::string}}},
      {"next", {}},
      {"end", {{"release_lobby", Kind::boolean}}},
      {"aggregator", {{"name", Kind::string}}},
      {"hold", {{"on", Kind::boolean}}},
      {"kick", {{"member", Kind::integer}, {"assignment", Kind::string}, {"reason", Kind::string}}},
      {"ban", {{"worker", Kind::string}, {"reason", Kind::string}}},
      {"plan", {{"runs", Kind::array}}},
  };
  return all;
}

std::optional<std::string> check_shape(std::string_view action, const json& body) {
  const auto shape = std::find_if(shapes().begin(), shapes().end(),
                                  [&](const Shape& s) { return s.action == action; });
  if (shape == shapes().end()) return "no such control";
  for (const auto& item : body.items()) {
    const std::string& key = item.key();
    const json& value = item.value();
    const auto f = std::find_if(shape->fields.begin(), shape->fields.end(),
                                [&](const Field& x) { return x.key == key; });
    if (f == shape->fields.end()) {
      std::string takes;
      for (const Field& x : shape->fields)
        takes += (takes.empty() ? "" : ", ") + std::string(x.key);
      return "unknown field '" + key + "' (" + std::string(action) + " takes " +
             (takes.empty() ? "none" : takes) + ")";
    }
    const bool fits = (f->kind == Kind::boolean && value.is_boolean()) ||
                      (f->kind == Kind::string && value.is_string()) ||
                      (f->kind == Kind::integer && value.is_number_integer()) ||
                      (f->kind == Kind::array && value.is_array());
    if (!fits) {
      constexpr std::string_view kinds[] = {"true or false", "a string", "a whole number",
                                            "a list"};
      return "'" + key + "' must be " + std::string(kinds[static_cast<int>(f->kind)]);
    }
  }
  return std::nullopt;
}

std::optional<std::string> check_aggregator(const std::string& name) {
  const auto names = agg::aggregator_names();
  if (std::find(names.begin(), names.end(), name) != names.end()) return std::nullopt;
  std::string all;
  for (const std::string_view n : names) all += (all.empty() ? "" : ", ") + std::string(n);
  return "no aggregator '" + name + "' (one of " + all + ")";
}

}  // namespace

bool detail::is_control(std::string_view action) {
  return std::any_of(shapes().begin(), shapes().end(),
                     [&](const Shape& c) { return c.action == action; });
}

std::optional<std::string> Dashboard::check_scenario(const std::string& name) {
  // Only the scenarios of config/scenarios, by name: never a path.
  const std::vector<std::string> names = sim::scenario_names(src_.config_dir);
  if (std::find(names.begin(), names.end(), name) == names.end()) {
    std::string all;
    for (const std::string& n : names) all += (all.empty() ? "" : ", ") + n;
    return "no scenario '" + name + "' (one of " + all + ")";
  }
  try {
    src_.scenario(name);
  } catch (const std::exception& e) {
    return "scenario '" + name + "' cannot be loaded: " + e.what();
  }
  return std::nullopt;
}

std::optional<std::string> Dashboard::check_plan_run(const json& run, study::PlanRun& out) {
  if (!run.is_object()) return "each run is an object {scenario, aggregator, duration_s}";
  for (const auto& [key, value] : run.items())
    if (key != "scenario" && key != "aggregator" && key != "duration_s")
      return "unknown field '" + key + "' in a run (scenario, aggregator, duration_s)";
  const std::optional<std::string> scenario = text_field(run, "scenario");
  const std::optional<std::string> aggregator = text_field(run, "aggregator");
  const auto duration = run.find("duration_s");
  if (!scenario || !aggregator || duration == run.end() || !duration->is_number())
    return "each run needs scenario, aggregator (strings) and duration_s (a number)";
  const double d = duration->get<double>();
  if (!(d > 0 && d <= 86400)) return "duration_s must be in (0, 86400]";
  if (auto e = check_aggregator(*aggregator)) return e;
  if (auto e = check_scenario(*scenario)) return e;
  out = {*scenario, *aggregator, d};
  return std::nullopt;
}

Dashboard::Control Dashboard::control(std::string_view action, const json& body) {
  const double now = study::unix_now();
  study::Lobby* lobby = src_.lobby;
  const std::shared_ptr<const LiveState> st = src_.run.state();
  const auto ok = [](json extra = json::object()) {
    extra["ok"] = true;
    return Control{200, std::move(extra)};
  };
  const auto refuse = [](int status, std::string error) {
    return Control{status, {{"ok", false}, {"error", std::move(error)}}};
  };
  if (auto e = check_shape(action, body)) return refuse(400, *e);
  if (action == "call") {
    if (lobby == nullptr) return refuse(409, "the demo has no lobby: everyone flies at once");
    const int called = lobby->call(now);
    return called > 0 ? ok({{"called", called}})
                      : refuse(409, "nobody is waiting, or a flight is already on");
  }
  if (action == "start" || action == "next") {
    if (lobby != nullptr) {
      if (action == "start")
        return lobby->start_now(now) ? ok() : refuse(409, "no call is on: call the lobby first");
      return lobby->next_run(now) ? ok({{"run", src_.run.run_id()}})
                                  : refuse(409, "no flight is on");
    }
    // The demo: a new run (of this scenario and aggregator unless named).
    std::string scenario = st->scenario->name, aggregator = st->aggregator;
    if (auto s = text_field(body, "scenario")) scenario = *s;
    if (auto a = text_field(body, "aggregator")) aggregator = *a;
    if (auto e = check_aggregator(aggregator)) return refuse(400, *e);
    if (auto e = check_scenario(scenario)) return refuse(400, *e);
    return ok({{"run",
                src_.run.begin(src_.scenario(scenario), aggregator, rows::RunOutcome::restarted)}});
  }
  if (action == "end") {
    if (lobby != nullptr)
      return lobby->end_flight(now, body.value("release_lobby", false))
                 ? ok()
                 : refuse(409, "no flight is on");
    if (!st->active) return refuse(409, "no run is on");
    src_.run.end(rows::RunOutcome::ended);
    return ok();
  }
  if (action == "aggregator") {
    const std::optional<std::string> name = text_field(body, "name");
    if (!name) return refuse(400, "give the aggregator's name");
    if (auto e = check_aggregator(*name)) return refuse(400, *e);
    if (lobby != nullptr) {
      const std::int64_t run = lobby->switch_aggregator(*name, now);
      return ok({{"run", run > 0 ? json(run) : json(nullptr)}, {"next_flight", run == 0}});
    }
    return ok({{"run", src_.run.begin(*st->scenario, *name, rows::RunOutcome::switched)}});
  }
  if (action == "hold") {
    if (!body.contains("on")) return refuse(400, "on must be true or false");
    const bool on = body["on"].get<bool>();
    src_.run.hold(on);
    return ok({{"held", on}});
  }
  if (action == "kick" || action == "ban") {
    const std::optional<std::string> reason = text_field(body, "reason");
    if (!reason || reason->empty() || reason->size() > 200)
      return refuse(400, "give a reason (1 to 200 characters)");
    if (action == "ban") {
      const std::optional<std::string> worker = text_field(body, "worker");
      if (!worker || worker->empty() || worker->size() > 64)
        return refuse(400, "worker must be a workerId");
      if (lobby != nullptr)
        lobby->ban(*worker, *reason, now);
      else if (src_.ban_name)
        src_.ban_name(*worker);
      return ok({{"worker", *worker}});
    }
    std::optional<std::string> assignment = text_field(body, "assignment");
    std::optional<agg::MemberId> member;
    if (body.contains("member")) {
      const json& m = body["member"];
      if (!m.is_number_unsigned() || m.get<std::uint64_t>() > UINT32_MAX)
        return refuse(400, "member must be a member id (0 to 4294967295)");
      member = m.get<agg::MemberId>();
    }
    if (!assignment && !member) return refuse(400, "give member (a number) or assignment");
    if (member && *member < static_cast<agg::MemberId>(bots_))
      return refuse(409, "a simulated member cannot be kicked");
    if (lobby != nullptr) {
      if (!assignment)
        for (const study::Lobby::AssignmentView& a : lobby->assignments(now))
          if (a.member == *member && !study::is_terminal(a.phase)) assignment = a.assignment;
      if (!assignment || !lobby->kick(*assignment, *reason, now))
        return refuse(404, "no such worker in the study (or already gone)");
      return ok({{"assignment", *assignment}});
    }
    if (!member || !src_.kick_member) return refuse(400, "give member (a number)");
    const int closed = src_.kick_member(*member, "You have been removed: " + *reason);
    return closed > 0 ? ok({{"closed", closed}}) : refuse(404, "no such member is connected");
  }
  // plan
  if (lobby == nullptr) return refuse(409, "the demo has no plan");
  const auto runs = body.find("runs");
  if (runs == body.end() || runs->size() > 100)
    return refuse(400, "runs must be a list of at most 100 runs");
  std::vector<study::PlanRun> rest;
  for (const json& r : *runs) {
    study::PlanRun p;
    if (auto e = check_plan_run(r, p)) return refuse(400, *e);
    rest.push_back(std::move(p));
  }
  if (!lobby->set_plan(rest)) return refuse(409, "the plan cannot be empty between flights");
  return ok({{"runs", rest.size()}});
}

void Dashboard::log_action(std::string_view action, const json& asked, const Control& answer,
                           const LiveState& st, double run_t, const std::string& address) {
  const json data{{"asked", asked}, {"answer", answer.body}};
  const std::int64_t run = st.active ? st.run : 0;
  src_.store.append(
      rows::AdminAction{study::unix_now(), std::string(action), run, run_t, dump(data), address});
  if (run > 0)
    src_.store.append(rows::Event{run, run_t, "admin_" + std::string(action), 0, dump(data)});
  if (answer.status == 200)
    log().info("admin: {} {} from {}", action, dump(asked), address);
  else
    log().info("admin: {} refused ({}) from {}", action, answer.body.value("error", ""), address);
}

}  // namespace crowddrone::server::admin
