#include "server/live/config.hpp"

#include <boost/asio/ip/address.hpp>
#include <fstream>
#include <functional>
#include <nlohmann/json.hpp>
#include <sstream>
#include <vector>

#include "aggregators/aggregator.hpp"
#include "sim/bots.hpp"

namespace crowddrone::server {

namespace {

using nlohmann::json;

// One configuration key: how to set it from JSON, and its check.
struct Key {
  std::string name;
  std::function<void(Config&, const json&)> set;  // throws std::invalid_argument("expected ...")
};

double as_number(const json& v, double lo, double hi) {
  if (!v.is_number()) throw std::invalid_argument("expected a number");
  const double d = v.get<double>();
  if (!(d >= lo && d <= hi))
    throw std::invalid_argument("expected a number in [" + json(lo).dump() + ", " +
                                json(hi).dump() + "]");
  return d;
}
long long as_integer(const json& v, long long lo, long long hi) {
  if (!v.is_number_integer()) throw std::invalid_argument("expected a whole number");
  const long long n = v.get<long long>();
  if (n < lo || n > hi)
    throw std::invalid_argument("expected a whole number in [" + std::to_string(lo) + ", " +
                                std::to_string(hi) + "]");
  return n;
}
// A number of the run section: any number here; its range is the layer's own
// (agg::validate, sim::validate), checked by apply() once the key is set.
double run_number(const Config&, const json& v) {
  if (!v.is_number()) throw std::invalid_argument("expected a number");
  return v.get<double>();
}

// The run section's ranges, from the aggregators and the simulator: an error
// names the field ("alpha: expected ..."), which apply() prefixes with "run.".
std::string check_run(const Config& c) {
  std::string why = agg::validate(c.run.params);
  if (why.empty()) why = sim::validate(c.run.arena);
  return why;
}

// Throws "unknown aggregator 'x' (valid: mob, ...)" unless `name` is registered.
void check_aggregator(const std::string& name) {
  std::string list;
  for (std::string_view n : agg::aggregator_names()) {
    if (n == name) return;
    list += (list.empty() ? "" : ", ") + std::string(n);
  }
  throw std::invalid_argument("unknown aggregator '" + name + "' (valid: " + list + ")");
}

std::string as_string(const json& v) {
  if (!v.is_string()) throw std::invalid_argument("expected a string");
  return v.get<std::string>();
}
// An array of strings, or one string of comma-separated ones (as a flag gives it).
std::vector<std::string> as_string_list(const json& v) {
  std::vector<std::string> out;
  if (v.is_string()) {
    std::string_view rest = v.get_ref<const std::string&>();
    while (!rest.empty()) {
      const std::size_t comma = std::min(rest.find(','), rest.size());
      if (comma > 0) out.emplace_back(rest.substr(0, comma));
      rest.remove_prefix(std::min(comma + 1, rest.size()));
    }
    return out;
  }
  if (!v.is_array()) throw std::invalid_argument("expected an array of strings");
  for (const json& e : v) {
    if (!e.is_string()) throw std::invalid_argument("expected an array of strings");
    out.push_back(e.get<std::string>());
  }
  return out;
}
bool as_bool(const json& v) {
  if (!v.is_boolean()) throw std::invalid_argument("expected true or false");
  return v.get<bool>();
}

// study.plan: "scenario:aggregator:seconds,..." or a JSON array of
// {"scenario":..,"aggregator":..,"duration_s":..}. Aggregators are checked
// here, scenarios when the server loads them.
std::vector<study::PlanRun> as_plan(const json& v) {
  std::vector<study::PlanRun> plan;
  if (v.is_string()) {
    plan = study::parse_plan(v.get<std::string>());
  } else if (v.is_array()) {
    for (const json& r : v) {
      if (!r.is_object()) throw std::invalid_argument("expected objects in the plan");
      study::PlanRun run;
      for (auto it = r.begin(); it != r.end(); ++it) {
        if (it.key() == "scenario")
          run.scenario = as_string(*it);
        else if (it.key() == "aggregator")
          run.aggregator = as_string(*it);
        else if (it.key() == "duration_s")
          run.duration_s = as_number(*it, 1e-3, 86400);
        else
          throw std::invalid_argument("unknown plan field '" + it.key() +
                                      "' (scenario, aggregator, duration_s)");
      }
      plan.push_back(run);
    }
  } else {
    throw std::invalid_argument("expected scenario:aggregator:seconds,... or an array of runs");
  }
  for (const study::PlanRun& r : plan) check_aggregator(r.aggregator);
  return plan;
}

const std::vector<Key>& keys() {
  static const std::vector<Key> table = {
      {"server.bind", [](Config& c, const json& v) { c.server.bind = as_string(v); }},
      {"server.port",
       [](Config& c, const json& v) { c.server.port = static_cast<int>(as_integer(v, 0, 65535)); }},
      {"server.threads",
       [](Config& c, const json& v) { c.server.threads = static_cast<int>(as_integer(v, 1, 64)); }},
      {"server.static_dir", [](Config& c, const json& v) { c.server.static_dir = as_string(v); }},
      {"server.video_congestion",
       [](Config& c, const json& v) { c.server.video_congestion = as_string(v); }},
      {"server.max_connections",
       [](Config& c, const json& v) {
         c.server.max_connections = static_cast<int>(as_integer(v, 1, 100000));
       }},
      {"server.max_http",
       [](Config& c, const json& v) {
         c.server.max_http = static_cast<int>(as_integer(v, 1, 100000));
       }},
      {"server.max_workers",
       [](Config& c, const json& v) {
         c.server.max_workers = static_cast<int>(as_integer(v, 0, 100000));
       }},
      {"server.max_viewers",
       [](Config& c, const json& v) {
         c.server.max_viewers = static_cast<int>(as_integer(v, 0, 100000));
       }},
      {"server.header_timeout_s",
       [](Config& c, const json& v) { c.server.header_timeout_s = as_number(v, 0.1, 3600); }},
      {"server.tls_cert", [](Config& c, const json& v) { c.server.tls_cert = as_string(v); }},
      {"server.tls_key", [](Config& c, const json& v) { c.server.tls_key = as_string(v); }},
      {"server.redirect_http_port",
       [](Config& c, const json& v) {
         c.server.redirect_http_port = static_cast<int>(as_integer(v, 0, 65535));
       }},
      {"server.allowed_origins",
       [](Config& c, const json& v) {
         std::vector<std::string> list = as_string_list(v);
         for (const std::string& o : list)
           if (o != "*" && !o.starts_with("https://") && !o.starts_with("http://"))
             throw std::invalid_argument("expected origins such as https://study.example.org, "
                                         "or *");
         c.server.allowed_origins = std::move(list);
       }},
      {"server.trusted_proxies",
       [](Config& c, const json& v) {
         std::vector<std::string> list = as_string_list(v);
         for (std::string& a : list) {
           boost::system::error_code ec;
           const auto address = boost::asio::ip::make_address(a, ec);
           if (ec) throw std::invalid_argument("expected IP addresses ('" + a + "' is not one)");
           a = address.to_string();
         }
         c.server.trusted_proxies = std::move(list);
       }},
      {"server.request_timeout_s",
       [](Config& c, const json& v) { c.server.request_timeout_s = as_number(v, 0.1, 3600); }},
      {"server.max_request_body_bytes",
       [](Config& c, const json& v) {
         c.server.max_request_body_bytes = static_cast<int>(as_integer(v, 0, 1 << 24));
       }},
      {"server.max_ws_frame_bytes",
       [](Config& c, const json& v) {
         c.server.max_ws_frame_bytes = static_cast<int>(as_integer(v, 64, 1 << 20));
       }},
      {"server.state_hz",
       [](Config& c, const json& v) { c.server.state_hz = as_number(v, 0.1, 100); }},
      {"server.realtime_loop",
       [](Config& c, const json& v) { c.server.realtime_loop = as_bool(v); }},
      {"server.log_level",
       [](Config& c, const json& v) {
         const std::string level = as_string(v);
         for (const char* l : {"trace", "debug", "info", "warn", "error", "critical", "off"})
           if (level == l) {
             c.server.log_level = level;
             return;
           }
         throw std::invalid_argument("expected trace, debug, info, warn, error, critical or off");
       }},
      {"database", [](Config& c, const json& v) { c.database = as_string(v); }},
      {"run.scenario", [](Config& c, const json& v) { c.run.scenario = as_string(v); }},
      {"run.aggregator",
       [](Config& c, const json& v) {
         const std::string name = as_string(v);
         check_aggregator(name);
         c.run.aggregator = name;
       }},
      {"run.window_s", [](Config& c, const json& v) { c.run.params.window_s = run_number(c, v); }},
      {"run.alpha", [](Config& c, const json& v) { c.run.params.alpha = run_number(c, v); }},
      {"run.w0", [](Config& c, const json& v) { c.run.params.w0 = run_number(c, v); }},
      {"run.hold_s", [](Config& c, const json& v) { c.run.arena.hold_s = run_number(c, v); }},
      {"run.max_speed_mps",
       [](Config& c, const json& v) { c.run.arena.max_speed_mps = run_number(c, v); }},
      {"run.max_yaw_rate_rps",
       [](Config& c, const json& v) { c.run.arena.max_yaw_rate_rps = run_number(c, v); }},
      {"run.dt_s", [](Config& c, const json& v) { c.run.arena.dt_s = run_number(c, v); }},
      {"run.sample_hz", [](Config& c, const json& v) { c.run.arena.sample_hz = run_number(c, v); }},
      {"run.seed",
       [](Config& c, const json& v) {
         c.run.arena.seed = static_cast<std::uint64_t>(as_integer(v, 0, 9'000'000'000'000'000LL));
       }},
      {"run.bots",
       [](Config& c, const json& v) {
         const std::string spec = as_string(v);
         try {
           if (!spec.empty()) sim::parse_crowd(spec);  // throws with what is valid
         } catch (const std::runtime_error& e) {  // a human@FILE model that cannot be read
           throw std::invalid_argument(e.what());
         }
         c.run.bots = spec;
       }},
      {"video.width",
       [](Config& c, const json& v) { c.video.width = static_cast<int>(as_integer(v, 16, 4096)); }},
      {"video.height",
       [](Config& c, const json& v) {
         c.video.height = static_cast<int>(as_integer(v, 16, 4096));
       }},
      {"video.fov_deg", [](Config& c, const json& v) { c.video.fov_deg = as_number(v, 10, 170); }},
      {"video.fps", [](Config& c, const json& v) { c.video.fps = as_number(v, 0.5, 120); }},
      {"video.adapt", [](Config& c, const json& v) { c.video.adapt = as_bool(v); }},
      {"video.jpeg_quality",
       [](Config& c, const json& v) {
         c.video.jpeg_quality = static_cast<int>(as_integer(v, 1, 100));
       }},
      {"study.enabled", [](Config& c, const json& v) { c.study.enabled = as_bool(v); }},
      {"study.plan", [](Config& c, const json& v) { c.study.plan = as_plan(v); }},
      {"study.shuffle", [](Config& c, const json& v) { c.study.shuffle = as_bool(v); }},
      {"study.heartbeat_timeout_s",
       [](Config& c, const json& v) { c.study.heartbeat_timeout_s = as_number(v, 1, 3600); }},
      {"study.away_drop_s",
       [](Config& c, const json& v) { c.study.away_drop_s = as_number(v, 0, 86400); }},
      {"study.call_response_s",
       [](Config& c, const json& v) { c.study.call_response_s = as_number(v, 1, 3600); }},
      {"study.call_warning_s",
       [](Config& c, const json& v) { c.study.call_warning_s = as_number(v, 0, 600); }},
      {"study.max_missed_calls",
       [](Config& c, const json& v) {
         c.study.max_missed_calls = static_cast<int>(as_integer(v, 1, 100));
       }},
      {"study.auto_call", [](Config& c, const json& v) { c.study.auto_call = as_bool(v); }},
      {"study.min_crowd",
       [](Config& c, const json& v) {
         c.study.min_crowd = static_cast<int>(as_integer(v, 1, 100000));
       }},
      {"study.flight_size",
       [](Config& c, const json& v) {
         c.study.flight_size = static_cast<int>(as_integer(v, 0, 100000));
       }},
      {"study.lobby_target",
       [](Config& c, const json& v) {
         c.study.lobby_target = static_cast<int>(as_integer(v, 0, 100000));
       }},
      {"study.join_mid_run", [](Config& c, const json& v) { c.study.join_mid_run = as_bool(v); }},
      {"study.lobby_max_wait_s",
       [](Config& c, const json& v) { c.study.lobby_max_wait_s = as_number(v, 1, 7 * 86400); }},
      {"study.waiting_pay_usd_per_min",
       [](Config& c, const json& v) { c.study.waiting_pay_usd_per_min = as_number(v, 0, 100); }},
      {"study.base_reward_usd",
       [](Config& c, const json& v) { c.study.base_reward_usd = as_number(v, 0, 1000); }},
      {"study.min_votes_per_min",
       [](Config& c, const json& v) { c.study.min_votes_per_min = as_number(v, 0, 600); }},
      {"study.min_active_share",
       [](Config& c, const json& v) { c.study.min_active_share = as_number(v, 0, 1); }},
      {"study.require_hit", [](Config& c, const json& v) { c.study.require_hit = as_bool(v); }},
      {"study.allow_repeat", [](Config& c, const json& v) { c.study.allow_repeat = as_bool(v); }},
      {"study.allow_anonymous",
       [](Config& c, const json& v) { c.study.allow_anonymous = as_bool(v); }},
      {"study.token_ttl_s",
       [](Config& c, const json& v) { c.study.token_ttl_s = as_number(v, 60, 365 * 86400); }},
      {"study.secret",
       [](Config& c, const json& v) {
         const std::string s = as_string(v);
         if (!s.empty() && s.size() < 16)
           throw std::invalid_argument("expected at least 16 characters (or empty)");
         c.study.secret = s;
       }},
      {"admin.token",
       [](Config& c, const json& v) {
         const std::string t = as_string(v);
         if (!t.empty() && t.size() < 16)
           throw std::invalid_argument("expected at least 16 characters (or empty: random)");
         c.admin.token = t;
       }},
      {"mturk.endpoint",
       [](Config& c, const json& v) {
         const std::string e = as_string(v);
         if (!e.empty() && !e.starts_with("https://") && !e.starts_with("http://"))
           throw std::invalid_argument("expected an https:// URL (or empty: the sandbox)");
         c.mturk.endpoint = e;
       }},
      {"mturk.live", [](Config& c, const json& v) { c.mturk.live = as_bool(v); }},
      {"mturk.profile", [](Config& c, const json& v) { c.mturk.profile = as_string(v); }},
      {"mturk.url",
       [](Config& c, const json& v) {
         const std::string u = as_string(v);
         if (!u.empty() && !u.starts_with("https://") && !u.starts_with("http://"))
           throw std::invalid_argument("expected the study page's https:// URL");
         c.mturk.url = u;
       }},
      {"mturk.title", [](Config& c, const json& v) { c.mturk.title = as_string(v); }},
      {"mturk.description", [](Config& c, const json& v) { c.mturk.description = as_string(v); }},
      {"mturk.keywords", [](Config& c, const json& v) { c.mturk.keywords = as_string(v); }},
      {"mturk.duration_s",
       [](Config& c, const json& v) {
         c.mturk.duration_s = static_cast<int>(as_integer(v, 30, 365LL * 86400));
       }},
      {"mturk.lifetime_s",
       [](Config& c, const json& v) {
         c.mturk.lifetime_s = static_cast<int>(as_integer(v, 30, 365LL * 86400));
       }},
      {"mturk.auto_approve_s",
       [](Config& c, const json& v) {
         c.mturk.auto_approve_s = static_cast<int>(as_integer(v, 0, 30LL * 86400));
       }},
      {"mturk.frame_height",
       [](Config& c, const json& v) {
         c.mturk.frame_height = static_cast<int>(as_integer(v, 0, 10000));
       }},
      {"mturk.min_approval",
       [](Config& c, const json& v) {
         c.mturk.min_approval = static_cast<int>(as_integer(v, 0, 100));
       }},
      {"mturk.locale", [](Config& c, const json& v) { c.mturk.locale = as_string(v); }},
      {"mturk.exclude_previous",
       [](Config& c, const json& v) { c.mturk.exclude_previous = as_bool(v); }},
      {"mturk.batch",
       [](Config& c, const json& v) { c.mturk.batch = static_cast<int>(as_integer(v, 1, 1000)); }},
      {"mturk.margin",
       [](Config& c, const json& v) { c.mturk.margin = static_cast<int>(as_integer(v, 0, 1000)); }},
      {"mturk.max_open_hits",
       [](Config& c, const json& v) {
         c.mturk.max_open_hits = static_cast<int>(as_integer(v, 1, 1000));
       }},
      {"mturk.budget_usd",
       [](Config& c, const json& v) { c.mturk.budget_usd = as_number(v, 0, 1e6); }},
      {"mturk.poll_s", [](Config& c, const json& v) { c.mturk.poll_s = as_number(v, 0.05, 3600); }},
      {"limits.votes_per_s",
       [](Config& c, const json& v) { c.limits.votes_per_s = as_number(v, 0.1, 1000); }},
      {"limits.vote_burst",
       [](Config& c, const json& v) {
         c.limits.vote_burst = static_cast<int>(as_integer(v, 1, 1000));
       }},
      {"limits.messages_per_s",
       [](Config& c, const json& v) { c.limits.messages_per_s = as_number(v, 0.1, 100000); }},
      {"limits.message_burst",
       [](Config& c, const json& v) {
         c.limits.message_burst = static_cast<int>(as_integer(v, 1, 100000));
       }},
      {"limits.bad_messages",
       [](Config& c, const json& v) {
         c.limits.bad_messages = static_cast<int>(as_integer(v, 1, 100000));
       }},
      {"limits.http_per_address",
       [](Config& c, const json& v) {
         c.limits.http_per_address = static_cast<int>(as_integer(v, 0, 100000));
       }},
      {"limits.workers_per_address",
       [](Config& c, const json& v) {
         c.limits.workers_per_address = static_cast<int>(as_integer(v, 0, 100000));
       }},
      {"limits.viewers_per_address",
       [](Config& c, const json& v) {
         c.limits.viewers_per_address = static_cast<int>(as_integer(v, 0, 100000));
       }},
      {"limits.members_per_minute",
       [](Config& c, const json& v) {
         c.limits.members_per_minute = static_cast<int>(as_integer(v, 0, 100000));
       }},
  };
  return table;
}

void apply(Config& c, const std::string& key, const json& v, const std::string& where) {
  for (const Key& k : keys()) {
    if (k.name != key) continue;
    Config next = c;
    try {
      k.set(next, v);
    } catch (const std::invalid_argument& e) {
      throw ConfigError(where + key + ": " + e.what());
    }
    if (key.rfind("run.", 0) == 0) {
      if (std::string why = check_run(next); !why.empty()) {
        std::string message = where + "run.";
        message += why;
        throw ConfigError(message);
      }
    }
    c = std::move(next);
    return;
  }
  throw ConfigError(where + "unknown key '" + key + "'");
}

void walk(Config& c, const json& obj, const std::string& prefix, const std::string& where) {
  for (auto it = obj.begin(); it != obj.end(); ++it) {
    const std::string key = prefix.empty() ? it.key() : prefix + "." + it.key();
    if (it->is_object())
      walk(c, *it, key, where);
    else
      apply(c, key, *it, where);
  }
}

}  // namespace

Config load_config(const std::filesystem::path& file, const Config& base) {
  std::ifstream in(file);
  if (!in) throw ConfigError(file.string() + ": cannot open the configuration file");
  std::stringstream text;
  text << in.rdbuf();
  const json j = json::parse(text.str(), nullptr, false);
  if (j.is_discarded()) throw ConfigError(file.string() + ": not valid JSON");
  if (!j.is_object()) throw ConfigError(file.string() + ": expected a JSON object");
  Config c = base;
  walk(c, j, "", file.string() + ": ");
  return c;
}

void set_config_value(Config& config, const std::string& key, const std::string& value) {
  // Flags are text: a number, true/false, or else a string.
  json v = json::parse(value, nullptr, false);
  if (v.is_discarded() || v.is_object() || v.is_array()) v = value;
  if (v.is_number() || v.is_boolean()) {
    // A key that wants a string takes the text as given ("seed" excepted).
    for (const char* s : {"server.bind",
                          "server.static_dir",
                          "server.log_level",
                          "server.tls_cert",
                          "server.tls_key",
                          "server.allowed_origins",
                          "server.trusted_proxies",
                          "database",
                          "run.scenario",
                          "run.aggregator",
                          "run.bots",
                          "study.plan",
                          "study.secret",
                          "admin.token",
                          "mturk.endpoint",
                          "mturk.profile",
                          "mturk.url",
                          "mturk.title",
                          "mturk.description",
                          "mturk.keywords",
                          "mturk.locale"})
      if (key == s) v = value;
  }
  apply(config, key, v, "");
}

void validate(const Config& c) {
  if (std::string why = check_run(c); !why.empty()) throw ConfigError("run." + why);
  if (c.server.tls_cert.empty() != c.server.tls_key.empty())
    throw ConfigError("server.tls_cert and server.tls_key: expected both (HTTPS) or neither");
  if (c.server.redirect_http_port != 0 && c.server.tls_cert.empty())
    throw ConfigError("server.redirect_http_port: expected server.tls_cert and tls_key too");
}

}  // namespace crowddrone::server
