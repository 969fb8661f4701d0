// `crowddrone hits review` and `hits pay`: every submitted assignment of the
// database's own HITs judged against the log, and each payment a row of
// payments written before the call and settled after it (Store::write_now),
// so that pay run twice, or again after a crash half way, pays nobody twice.
#include <algorithm>
#include <functional>
#include <iomanip>
#include <iostream>
#include <map>
#include <optional>
#include <set>
#include <string>
#include <vector>

#include "server/cli/hits.hpp"
#include "server/store/mturk_log.hpp"
#include "server/store/study_log.hpp"
#include "server/study/lobby.hpp"
#include "server/study/phases.hpp"

namespace crowddrone::server::hits_cli {

namespace {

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
    using study::ExitStatus;
    // (No exit status yet reads as completed: neither sent away nor sent off.)
    const ExitStatus exit = (d.owed ? study::parse_exit(d.owed->exit_status) : std::nullopt)
                                .value_or(ExitStatus::completed);
    const bool sent_away = exit == ExitStatus::released || exit == ExitStatus::lobby_timeout;
    if (d.a.status == "Approved")
      d.verdict = "approved";
    else if (d.a.status == "Rejected")
      d.verdict = "rejected";
    else if (took_part)
      d.verdict = "approve";
    else  // never rejected for being sent away by the study: left for review
      d.verdict = sent_away ? "review" : not_participated;
    // Waiting pay to everyone who waited, but not after a kick or a block.
    if (d.owed && exit != ExitStatus::kicked && exit != ExitStatus::blocked)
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

}  // namespace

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

}  // namespace crowddrone::server::hits_cli
