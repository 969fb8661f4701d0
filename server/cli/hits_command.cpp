// `crowddrone hits SUBCOMMAND`: the study's HITs on Mechanical Turk. Every
// API call is a row of the database's mturk_calls, every HIT posted or
// expired a row of hits, every payment a row of payments written before the
// call and settled after it (Store::write_now), so `hits pay` run twice, or
// again after a crash half way, pays nobody twice: a payment that is done is
// skipped, one that was requested is asked again with the same
// UniqueRequestToken, which MTurk refuses if the first call got through.
#include <unistd.h>

#include <algorithm>
#include <boost/asio/io_context.hpp>
#include <cmath>
#include <iomanip>
#include <iostream>
#include <map>
#include <optional>
#include <set>
#include <sstream>

#include "server/cli/cli.hpp"
#include "server/live/config.hpp"
#include "server/mturk/client.hpp"
#include "server/mturk/credentials.hpp"
#include "server/mturk/recruiter.hpp"
#include "server/store/mturk_log.hpp"
#include "server/store/store.hpp"
#include "server/store/study_log.hpp"
#include "server/study/lobby.hpp"

namespace crowddrone::server {
namespace {

namespace mt = mturk;

constexpr OptionSpec common_options[] = {
    {"db", "FILE", "the study's database (default: the configuration's `database`)"},
    {"endpoint", "URL", "the API's endpoint (default: the sandbox; mturk.endpoint)"},
    {"live", "", "production: real workers, real money (asks first unless --yes)"},
    {"profile", "NAME", "the AWS credentials profile (default: AWS_PROFILE, else default)"},
    {"yes", "", "do not ask for confirmation"},
    {"config", "FILE", "a configuration file over config/crowddrone.json (mturk.*, study.*)"},
    {"config-dir", "DIR", "where crowddrone.json is"},
    {"help", "", "this text"},
};

struct Sub {
  std::string_view name, usage, summary;
  std::vector<OptionSpec> options;  // besides the common ones
};

const std::vector<Sub>& subs() {
  static const std::vector<Sub> table = {
      {"create",
       "--url https://HOST/ --count N [--reward USD] [...]",
       "post HITs whose ExternalQuestion opens the study's page: N assignments in all, in HITs "
       "of at most mturk.batch (9: MTurk's fee doubles from 10)",
       {{"url", "URL", "the study's page (mturk.url)"},
        {"count", "N", "workers wanted: assignments in all"},
        {"reward", "USD", "per assignment (default study.base_reward_usd)"},
        {"title", "TEXT", "mturk.title"},
        {"description", "TEXT", "mturk.description"},
        {"keywords", "TEXT", "mturk.keywords"},
        {"duration", "TIME", "time a worker has per assignment, e.g. 30m (mturk.duration_s)"},
        {"lifetime", "TIME", "how long the HITs are listed, e.g. 1h (mturk.lifetime_s)"},
        {"auto-approve", "TIME", "approval after submission without review, e.g. 3d"},
        {"frame-height", "PX", "the ExternalQuestion's frame (mturk.frame_height)"},
        {"min-approval", "PERCENT", "workers' approval rate at least (0: none)"},
        {"locale", "CC", "workers' country, e.g. US (\"\": any)"},
        {"exclude-previous", "", "keep out workers who took part in this database's study"}}},
      {"list", "", "every HIT of the account, with its assignments", {}},
      {"expire",
       "--hit ID | --all",
       "stop a HIT (or every assignable HIT) from taking new workers",
       {{"hit", "ID", "the HIT"}, {"all", "", "every assignable HIT of the account"}}},
      {"balance", "", "the account's available balance", {}},
      {"review",
       "[--db FILE]",
       "submitted assignments beside what the log says they did, and what `pay` would do",
       {{"not-participated", "reject|review", "what pay does with who did not take part"}}},
      {"pay",
       "[--db FILE] [--dry-run]",
       "approve who took part, reject or leave the others, send waiting pay and bonuses: once",
       {{"dry-run", "", "print what would be done, call nothing"},
        {"not-participated", "reject|review",
         "who did not take part: rejected, or left for review (default; MTurk approves it "
         "after the auto-approval delay)"},
        {"reason", "TEXT", "the rejection's feedback"},
        {"bonus", "USD", "an extra bonus for each participant"}}},
      {"block",
       "--worker W --reason R",
       "block a worker on MTurk (and ban them from the lobby)",
       {{"worker", "W", "the workerId"}, {"reason", "R", "what they are told"}}},
      {"notify",
       "--workers W1,W2 --subject S --message M",
       "e-mail workers (to invite retained workers back)",
       {{"workers", "LIST", "workerIds, comma-separated"},
        {"subject", "S", "at most 200 characters"},
        {"message", "M", "at most 4096 characters"}}},
  };
  return table;
}

std::vector<OptionSpec> options_of(const Sub& s) {
  std::vector<OptionSpec> all(s.options);
  all.insert(all.end(), std::begin(common_options), std::end(common_options));
  return all;
}

void print_help(std::ostream& out) {
  out << "Usage: crowddrone hits SUBCOMMAND [OPTIONS]   (crowddrone hits SUBCOMMAND --help)\n"
         "The study's HITs on Mechanical Turk, through the Requester API (the sandbox unless "
         "--live).\nEvery call is logged in the database's mturk_calls table.\n\nSubcommands:\n";
  for (const Sub& s : subs()) {
    std::string left = "  ";
    left += s.name;
    left.resize(12, ' ');
    out << left << s.summary << "\n";
  }
  out << "\nCredentials: AWS_ACCESS_KEY_ID and AWS_SECRET_ACCESS_KEY (AWS_SESSION_TOKEN), else "
         "the profile in\nAWS_SHARED_CREDENTIALS_FILE or ~/.aws/credentials.\n";
}

/// Everything a subcommand needs: the settings, the store, the client.
struct Session {
  Config config;
  bool live = false;
  bool yes = false;
  std::unique_ptr<Store> store;
  boost::asio::io_context ioc;
  std::unique_ptr<mt::Client> client;

  explicit Session(const Options& opts) {
    const std::filesystem::path cdir = config_dir(opts);
    config = load_config(cdir / "crowddrone.json");
    if (auto file = opts.get("config")) config = load_config(*file, config);
    if (auto db = opts.get("db")) config.database = *db;
    yes = opts.has("yes");
    live = opts.has("live") || config.mturk.live;
    std::string url = config.mturk.endpoint;
    if (auto e = opts.get("endpoint")) url = *e;
    if (url.empty()) url = live ? mt::live_endpoint : mt::sandbox_endpoint;
    mt::Endpoint endpoint;
    try {
      endpoint = mt::parse_endpoint(url);
    } catch (const std::invalid_argument& e) {
      throw UsageError(e.what());
    }
    std::optional<std::string> profile = opts.get("profile");
    if (!profile && !config.mturk.profile.empty()) profile = config.mturk.profile;
    const mt::FoundCredentials found = mt::find_credentials(profile);
    store = std::make_unique<Store>(config.database);
    mt::ClientConfig cc{endpoint, found.credentials, {}, 30};
    client = std::make_unique<mt::Client>(ioc.get_executor(), std::move(cc), store.get());
  }
  ~Session() {
    if (store) store->close();
  }

  template <class T>
  T run(boost::asio::awaitable<T> task) {
    return mt::run_sync(ioc, std::move(task));
  }

  std::string where() const {
    return live ? "PRODUCTION (real money)" : "the endpoint " + client->endpoint().url;
  }

  /// True when the user agrees (or --yes); asked only on production.
  bool confirm(const std::string& what) const {
    if (yes || !live) return true;
    std::cout << what << " on " << where() << ". Go ahead? [y/N] " << std::flush;
    std::string answer;
    if (!std::getline(std::cin, answer)) return false;
    return answer == "y" || answer == "Y" || answer == "yes";
  }
};

std::string when(double unix_s) {
  if (unix_s <= 0) return "-";
  const std::time_t t = static_cast<std::time_t>(unix_s);
  std::tm tm{};
  gmtime_r(&t, &tm);
  char buf[32];
  std::strftime(buf, sizeof buf, "%Y-%m-%d %H:%M:%SZ", &tm);
  return buf;
}

std::string minutes(double s) {
  std::ostringstream o;
  o << std::fixed << std::setprecision(1) << s / 60.0;
  return o.str();
}

int integer_option(const Options& opts, std::string_view name, int fallback, int lo, int hi) {
  const double v = opts.number(name, fallback);
  if (v != std::floor(v) || v < lo || v > hi)
    throw UsageError("--" + std::string(name) + ": expected a whole number from " +
                     std::to_string(lo) + " to " + std::to_string(hi));
  return static_cast<int>(v);
}

/// The sizes of the HITs that carry `count` assignments, none over `batch`.
std::vector<int> split_count(int count, int batch) {
  std::vector<int> sizes;
  const int hits = (count + batch - 1) / batch;
  sizes.reserve(static_cast<std::size_t>(hits));
  for (int i = 0; i < hits; ++i) sizes.push_back(count / hits + (i < count % hits ? 1 : 0));
  return sizes;
}

int create(Session& s, const Options& opts) {
  mt::Settings m = s.config.mturk;
  if (auto v = opts.get("url")) m.url = *v;
  if (m.url.empty()) throw UsageError("--url is required (the study's page, https://HOST/)");
  if (!m.url.starts_with("https://"))
    throw UsageError("--url: MTurk frames only https:// pages, got '" + m.url + "'");
  const int count = integer_option(opts, "count", 0, 1, 100000);
  if (!opts.has("count")) throw UsageError("--count is required (workers wanted)");
  const double reward = opts.number("reward", s.config.study.base_reward_usd);
  if (!(reward >= 0.01) || reward > 1000) throw UsageError("--reward: expected 0.01 to 1000 USD");
  for (auto [flag, field] : {std::pair{"title", &m.title}, std::pair{"description", &m.description},
                             std::pair{"keywords", &m.keywords}, std::pair{"locale", &m.locale}})
    if (auto v = opts.get(flag)) *field = *v;
  for (auto [flag, field] :
       {std::pair{"duration", &m.duration_s}, std::pair{"lifetime", &m.lifetime_s},
        std::pair{"auto-approve", &m.auto_approve_s}})
    if (auto v = opts.get(flag)) *field = static_cast<int>(parse_duration(*v));
  m.frame_height = integer_option(opts, "frame-height", m.frame_height, 0, 10000);
  m.min_approval = integer_option(opts, "min-approval", m.min_approval, 0, 100);
  const bool exclude = opts.has("exclude-previous") || m.exclude_previous;

  const std::vector<int> sizes = split_count(count, m.batch);
  double cost = 0;
  for (int n : sizes) cost += mt::hit_cost_usd(reward, n);
  std::cout << count << " assignments in " << sizes.size() << " HIT"
            << (sizes.size() == 1 ? "" : "s") << " at $" << mt::format_usd(reward) << ": $"
            << mt::format_usd(cost) << " with MTurk's fee, before any bonus\n";
  if (!s.confirm("Post them")) {
    std::cout << "Nothing posted.\n";
    return 1;
  }
  mt::HitSpec spec = mt::hit_spec(m, reward, 0);
  if (exclude) {
    mt::Exclusion excluded;
    spec.qualifications.push_back(s.run(mt::keep_out(*s.client, s.config.database, excluded)));
    std::cout << "Excluding " << excluded.workers.size() << " earlier participant"
              << (excluded.workers.size() == 1 ? "" : "s") << " (qualification " << excluded.type
              << ")\n";
  }
  const std::string site(s.live ? mt::live_worker_site : mt::sandbox_worker_site);
  for (int n : sizes) {
    spec.max_assignments = n;
    spec.unique_token = mt::request_token("create", random_hex(16));
    const mt::Hit h = s.run(s.client->create_hit(spec));
    s.store->write_now(rows::HitPosted{h.id, h.type_id, s.client->endpoint().url, m.url, m.title,
                                       reward, n, h.created_at, h.expires_at, "hits create"});
    std::cout << "HIT " << h.id << ": " << n << " assignments, expires " << when(h.expires_at)
              << "\n  workers: " << site << "/projects/" << h.group_id << "/tasks\n";
  }
  return 0;
}

int list(Session& s) {
  const std::vector<mt::Hit> hits = s.run(s.client->list_hits());
  std::set<std::string> ours;
  for (const StoredHit& h : load_hits(s.config.database)) ours.insert(h.hit);
  std::cout << std::left << std::setw(32) << "HIT" << std::setw(14) << "status" << std::setw(8)
            << "reward" << std::setw(22) << "free/pending/done/max" << std::setw(22) << "expires"
            << "title\n";
  for (const mt::Hit& h : hits) {
    std::ostringstream counts;
    counts << h.available << "/" << h.pending << "/" << h.completed << "/" << h.max_assignments;
    std::cout << std::setw(32) << (h.id + (ours.contains(h.id) ? "" : " *")) << std::setw(14)
              << h.status << std::setw(8) << ("$" + mt::format_usd(h.reward_usd)) << std::setw(22)
              << counts.str() << std::setw(22) << when(h.expires_at) << h.title << "\n";
  }
  std::cout << hits.size() << " HITs";
  if (std::any_of(hits.begin(), hits.end(), [&](const mt::Hit& h) { return !ours.contains(h.id); }))
    std::cout << " (* not in " << s.config.database << ")";
  std::cout << "\n";
  return 0;
}

int expire(Session& s, const Options& opts) {
  std::vector<std::string> ids;
  if (auto id = opts.get("hit")) {
    ids.push_back(*id);
  } else if (opts.has("all")) {
    for (const mt::Hit& h : s.run(s.client->list_hits()))
      if (h.status == "Assignable") ids.push_back(h.id);
  } else {
    throw UsageError("give --hit ID or --all");
  }
  if (ids.empty()) {
    std::cout << "No assignable HIT.\n";
    return 0;
  }
  if (!s.confirm("Expire " + std::to_string(ids.size()) + " HITs")) return 1;
  for (const std::string& id : ids) {
    s.run(s.client->update_expiration(id, 0));
    s.store->write_now(rows::HitExpired{id, study::unix_now()});
    std::cout << "expired " << id << "\n";
  }
  return 0;
}

int balance(Session& s) {
  const mt::Balance b = s.run(s.client->account_balance());
  std::cout << "available $" << mt::format_usd(b.available_usd) << ", on hold $"
            << mt::format_usd(b.on_hold_usd) << " (" << s.where() << ")\n";
  return 0;
}

// What `pay` does for one submitted assignment, from MTurk's side and the log's.
struct Due {
  mt::Assignment a;
  std::optional<PayRow> owed;  // none: the log never saw this assignment
  std::string verdict;  // approve, reject, review, approved, rejected; or refused: worker_mismatch,
                        // repeat, banned (listed, never approved nor bonused)
  std::string phase;    // the log's phase now
  double present_s = 0;  // first sighting to last heartbeat
  double waiting_usd = 0, bonus_usd = 0;
};

bool refused(const Due& d) {
  return d.verdict == "worker_mismatch" || d.verdict == "repeat" || d.verdict == "banned";
}

// Every submitted assignment of the database's own HITs on this endpoint
// (never a hitId a page's URL named), judged: the log's worker must be
// MTurk's, MTurk's worker must not be banned, and with study.allow_repeat
// off each MTurk worker is paid for one assignment only (the first accepted).
// Refusals are written to pay_refusals when `log_refusals`.
std::vector<Due> dues(Session& s, const std::string& not_participated, double bonus,
                      bool log_refusals) {
  std::map<std::string, PayRow> owed;
  for (PayRow& p : load_pay(s.config.database)) owed.emplace(p.assignment, std::move(p));
  std::map<std::string, StoredAssignment> seen;
  for (StoredAssignment& a : load_assignments(s.config.database))
    seen.emplace(a.assignment, std::move(a));
  std::set<std::string> banned;
  for (const rows::Ban& b : load_bans(s.config.database)) banned.insert(b.worker);
  std::set<std::string> hit_ids;
  for (const StoredHit& h : load_hits(s.config.database))
    if (h.endpoint == s.client->endpoint().url) hit_ids.insert(h.hit);
  std::vector<Due> out;
  for (const std::string& hit : hit_ids) {
    std::vector<mt::Assignment> listed;
    try {
      listed = s.run(s.client->list_assignments(hit));
    } catch (const mt::ApiError& e) {
      if (e.type != "RequestError") throw;
      continue;  // deleted: nothing of it to pay here
    }
    for (mt::Assignment& a : listed) {
      Due d;
      d.a = std::move(a);
      if (auto it = owed.find(d.a.id); it != owed.end()) d.owed = it->second;
      if (auto it = seen.find(d.a.id); it != seen.end()) {
        d.phase = it->second.phase;
        d.present_s = std::max(0.0, it->second.last_seen_at - it->second.first_seen_at);
      }
      out.push_back(std::move(d));
    }
  }
  // In the order MTurk's workers accepted: the first assignment of a worker is theirs.
  // (ties keep MTurk's order of each HIT's listing)
  std::stable_sort(out.begin(), out.end(),
                   [](const Due& x, const Due& y) { return x.a.accepted_at < y.a.accepted_at; });
  std::set<std::string> paid_workers;
  for (Due& d : out) {
    const bool took_part = d.owed && d.owed->participated;
    if (d.owed && d.owed->worker != d.a.worker)
      d.verdict = "worker_mismatch";
    else if (banned.contains(d.a.worker))
      d.verdict = "banned";
    else if (!s.config.study.allow_repeat && d.owed && paid_workers.contains(d.a.worker))
      d.verdict = "repeat";
    if (refused(d)) {
      if (log_refusals)
        s.store->write_now(rows::PayRefusal{d.a.id, d.a.hit, d.owed ? d.owed->worker : "",
                                            d.a.worker, d.verdict, study::unix_now()});
      std::cerr << "crowddrone hits: not paying " << d.a.id << ": " << d.verdict << " (MTurk's "
                << d.a.worker << ", the log's " << (d.owed ? d.owed->worker : "-") << ")\n";
      continue;
    }
    if (d.owed) paid_workers.insert(d.a.worker);
    const bool sent_away =
        d.owed && (d.owed->exit_status == "released" || d.owed->exit_status == "lobby_timeout");
    if (d.a.status == "Approved")
      d.verdict = "approved";
    else if (d.a.status == "Rejected")
      d.verdict = "rejected";
    else if (took_part)
      d.verdict = "approve";
    else  // never rejected for being sent away by the study: left for review
      d.verdict = sent_away ? "review" : not_participated;
    // Waiting pay to everyone who waited, but not after a kick or a block.
    if (d.owed && d.owed->exit_status != "kicked" && d.owed->exit_status != "blocked")
      d.waiting_usd = d.owed->waiting_usd;
    if (took_part) d.bonus_usd = bonus;
  }
  return out;
}

std::string not_participated_option(const Options& opts) {
  std::string v = opts.get("not-participated").value_or("review");
  if (v != "reject" && v != "review")
    throw UsageError("--not-participated: expected reject or review, got '" + v + "'");
  return v;
}

int review(Session& s, const Options& opts) {
  const std::vector<Due> all = dues(s, not_participated_option(opts), 0, true);
  std::cout << std::left << std::setw(16) << "worker" << std::setw(32) << "assignment"
            << std::setw(11) << "MTurk" << std::setw(15) << "log" << std::setw(7) << "votes"
            << std::setw(9) << "present" << std::setw(8) << "waited" << std::setw(9) << "owed"
            << "pay will\n";
  for (const Due& d : all) {
    std::cout << std::setw(16) << d.a.worker << std::setw(32) << d.a.id << std::setw(11)
              << d.a.status;
    if (d.owed) {
      const PayRow& p = *d.owed;
      std::cout << std::setw(15) << (p.exit_status.empty() ? d.phase : p.exit_status)
                << std::setw(7) << p.votes << std::setw(9) << (minutes(d.present_s) + "m")
                << std::setw(8) << (minutes(p.waiting_s) + "m") << std::setw(9)
                << ("$" + mt::format_usd(p.total_usd));
    } else {
      std::cout << std::setw(15) << "(not in log)" << std::setw(7) << "-" << std::setw(9) << "-"
                << std::setw(8) << "-" << std::setw(9) << "-";
    }
    std::cout << d.verdict;
    if (d.waiting_usd >= 0.01) std::cout << " + waiting $" << mt::format_usd(d.waiting_usd);
    std::cout << "\n";
  }
  std::cout << all.size() << " submitted assignments\n";
  return 0;
}

/// One payment, at most once: recorded before the call, settled after it.
/// Returns false when it failed (recorded as failed; a later run retries it).
bool pay_once(Session& s, const rows::PaymentRequested& p, const std::function<void()>& call,
              const std::function<bool(const mt::ApiError&)>& already_done) {
  s.store->write_now(p);
  try {
    call();
    s.store->write_now(rows::PaymentSettled{p.token, true, study::unix_now(), ""});
    return true;
  } catch (const mt::ApiError& e) {
    if (already_done(e)) {
      s.store->write_now(rows::PaymentSettled{p.token, true, study::unix_now(),
                                              "already done, per MTurk: " + e.message});
      return true;
    }
    s.store->write_now(rows::PaymentSettled{p.token, false, study::unix_now(), e.what()});
    std::cerr << "crowddrone hits pay: " << e.what() << "\n";
    return false;
  }
}

int pay(Session& s, const Options& opts) {
  const double bonus = opts.number("bonus", 0);
  if (bonus < 0 || bonus > 100) throw UsageError("--bonus: expected 0 to 100 USD");
  const std::string reason = opts.get("reason").value_or(
      "You did not take part in the flight as the HIT asked (see the HIT's instructions).");
  const std::vector<Due> all = dues(s, not_participated_option(opts), bonus, !opts.has("dry-run"));
  std::map<std::string, StoredPayment> before;
  for (StoredPayment& p : load_payments(s.config.database)) before.emplace(p.token, std::move(p));
  const auto paid = [&](const std::string& token) {
    auto it = before.find(token);
    return it != before.end() && it->second.state == "done";
  };
  // The plan: every call not yet done.
  struct Step {
    const Due* due;
    std::string kind;
    double usd;
  };
  std::vector<Step> steps;
  double bonus_total = 0;
  for (const Due& d : all) {
    // Approved or rejected on MTurk while our row says requested: the call got
    // through and its answer was lost (a crash). Settled now, not asked again.
    for (const char* kind : {"approve", "reject"}) {
      const auto it = before.find(mt::request_token(kind, d.a.id));
      if (!opts.has("dry-run") && it != before.end() && it->second.state != "done" &&
          d.verdict == (std::string(kind) == "approve" ? "approved" : "rejected"))
        s.store->write_now(rows::PaymentSettled{it->first, true, study::unix_now(),
                                                "already " + d.verdict + ", per MTurk"});
    }
    if (d.verdict == "approve" || d.verdict == "reject")
      if (!paid(mt::request_token(d.verdict, d.a.id))) steps.push_back({&d, d.verdict, 0});
    if (d.waiting_usd >= 0.01 && !paid(mt::request_token("waiting", d.a.id)))
      steps.push_back({&d, "waiting", d.waiting_usd});
    if (d.bonus_usd >= 0.01 && !paid(mt::request_token("bonus", d.a.id)))
      steps.push_back({&d, "bonus", d.bonus_usd});
  }
  for (const Step& st : steps) bonus_total += st.usd;
  std::cout << all.size() << " submitted assignments; " << steps.size() << " payments to make, $"
            << mt::format_usd(bonus_total) << " in bonuses ($"
            << mt::format_usd(bonus_total * (1.0 + mt::fee_rate(1))) << " with MTurk's fee)\n";
  for (const Step& st : steps)
    std::cout << "  " << st.kind << " " << st.due->a.id << " (" << st.due->a.worker << ")"
              << (st.usd > 0 ? " $" + mt::format_usd(st.usd) : "") << "\n";
  if (opts.has("dry-run") || steps.empty()) return 0;
  if (!s.confirm("Make these " + std::to_string(steps.size()) + " payments")) return 1;
  int failed = 0;
  const std::string endpoint = s.client->endpoint().url;
  for (const Step& st : steps) {
    const mt::Assignment& a = st.due->a;
    rows::PaymentRequested p{mt::request_token(st.kind, a.id),
                             a.id,
                             a.worker,
                             st.kind,
                             st.usd,
                             "",
                             endpoint,
                             study::unix_now()};
    std::function<void()> call;
    // Approve and reject are refused once done ("can be called with a status of: Submitted").
    auto status_done = [](const mt::ApiError& e) {
      return e.type == "RequestError" && e.message.find("Submitted") != std::string::npos;
    };
    std::function<bool(const mt::ApiError&)> already = status_done;
    if (st.kind == "approve") {
      p.reason = "Thank you for flying with the crowd.";
      p.amount_usd = st.due->owed ? st.due->owed->base_usd : 0;
      call = [&] { s.run(s.client->approve(a.id, p.reason)); };
    } else if (st.kind == "reject") {
      p.reason = reason;
      call = [&] { s.run(s.client->reject(a.id, p.reason)); };
    } else {
      p.reason = st.kind == "waiting" ? "Waiting pay: " + minutes(st.due->owed->waiting_s) +
                                            " minutes in the lobby waiting for the flight."
                                      : "A bonus for taking part in the flight.";
      call = [&] { s.run(s.client->send_bonus(a.worker, a.id, st.usd, p.reason, p.token)); };
      already = [](const mt::ApiError& e) { return e.token_already_used(); };
    }
    if (!pay_once(s, p, call, already)) ++failed;
  }
  std::cout << (steps.size() - static_cast<std::size_t>(failed)) << " payments made, " << failed
            << " failed" << (failed > 0 ? " (run hits pay again to retry them)" : "") << "\n";
  return failed > 0 ? 1 : 0;
}

int block(Session& s, const Options& opts) {
  const std::string worker = opts.required("worker");
  const std::string reason = opts.required("reason");
  if (!s.confirm("Block worker " + worker)) return 1;
  s.run(s.client->block_worker(worker, reason));
  s.store->write_now(rows::Ban{worker, study::unix_now(), reason});
  std::cout << "blocked " << worker << " on MTurk and in the lobby's bans\n";
  return 0;
}

int notify(Session& s, const Options& opts) {
  std::vector<std::string> workers;
  std::stringstream list(opts.required("workers"));
  for (std::string w; std::getline(list, w, ',');)
    if (!w.empty()) workers.push_back(w);
  if (workers.empty()) throw UsageError("--workers: no workerId given");
  const std::string subject = opts.required("subject");
  const std::string message = opts.required("message");
  if (subject.size() > 200) throw UsageError("--subject: at most 200 characters");
  if (message.size() > 4096) throw UsageError("--message: at most 4096 characters");
  if (!s.confirm("E-mail " + std::to_string(workers.size()) + " workers")) return 1;
  const auto failures = s.run(s.client->notify_workers(subject, message, workers));
  for (const mt::NotifyFailure& f : failures)
    std::cout << "not notified " << f.worker << ": " << f.code << " " << f.message << "\n";
  std::cout << (workers.size() - failures.size()) << " of " << workers.size()
            << " workers notified\n";
  return failures.empty() ? 0 : 1;
}

}  // namespace

int hits_command(std::span<const std::string> args) {
  if (args.empty() || args[0] == "--help" || args[0] == "-h") {
    print_help(args.empty() ? std::cerr : std::cout);
    return args.empty() ? 2 : 0;
  }
  const auto sub =
      std::find_if(subs().begin(), subs().end(), [&](const Sub& s) { return s.name == args[0]; });
  if (sub == subs().end()) throw UsageError("unknown subcommand 'hits " + args[0] + "'");
  const std::vector<OptionSpec> specs = options_of(*sub);
  const Options opts(args.subspan(1), specs);
  if (opts.has("help")) {
    std::cout << "Usage: crowddrone hits " << sub->name << " " << sub->usage << "\n"
              << sub->summary << ".\n\n"
              << describe(specs);
    return 0;
  }
  try {
    Session s(opts);
    if (sub->name == "create") return create(s, opts);
    if (sub->name == "list") return list(s);
    if (sub->name == "expire") return expire(s, opts);
    if (sub->name == "balance") return balance(s);
    if (sub->name == "review") return review(s, opts);
    if (sub->name == "pay") return pay(s, opts);
    if (sub->name == "block") return block(s, opts);
    return notify(s, opts);
  } catch (const UsageError&) {
    throw;
  } catch (const std::exception& e) {
    std::cerr << "crowddrone hits " << sub->name << ": " << e.what() << "\n";
    return 1;
  }
}

}  // namespace crowddrone::server
