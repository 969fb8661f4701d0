// Attacks on the study's trust, as someone who edits the page's URL makes them:
// the real binary over loopback, the MTurk test double holding the HITs and
// assignments (pending, submitted, with their WorkerIds), the study's log in
// a real SQLite file read back after the server stopped. Each case is
// refused or neutralised.
#include <signal.h>

#include <map>
#include <set>
#include <thread>

#include "server/store/store.hpp"
#include "tests/mturk/fake_mturk.hpp"
#include "tests/mturk/hits_support.hpp"
#include "tests/support/loopback.hpp"
#include "tests/support/server_process.hpp"

using namespace loopback;
using namespace hits_support;
using crowddrone::server::Store;
namespace rows = crowddrone::server::rows;

namespace {

const std::string admin = "test-admin-token-0123456789";

std::string page(const std::string& worker, const std::string& assignment, const std::string& hit) {
  return "/ws?workerId=" + worker + "&assignmentId=" + assignment + "&hitId=" + hit +
         "&turkSubmitTo=https%3A%2F%2Fworkersandbox.mturk.com";
}

// Reads until a phase message with `phase`, or an error: returns it (null on timeout).
nlohmann::json until_phase_or_error(Client& c, const std::string& phase,
                                    std::chrono::milliseconds limit = 8000ms) {
  return read_until([&c](std::chrono::milliseconds t) { return c.read(t); },
                    [&](const nlohmann::json& j) {
                      return j.value("type", "") == "error" ||
                             (j.value("type", "") == "phase" && j.value("phase", "") == phase);
                    },
                    limit);
}

// Posts `count` assignments of the study page for the study of `db`; returns the new HITs' ids.
std::vector<std::string> post_hits(fake_mturk::FakeMturk& fake, const fs::path& dir,
                                   const fs::path& db, int count) {
  const std::size_t before = fake.hits().size();
  const Ran r =
      hits(dir, {"create", "--url", "https://study.example/", "--count", std::to_string(count),
                 "--db", db.string(), "--endpoint", fake.endpoint()});
  INFO(r.out << r.err);
  REQUIRE(r.status == 0);
  std::vector<std::string> ids;
  const auto all = fake.hits();
  for (std::size_t i = before; i < all.size(); ++i) ids.push_back(all[i].id);
  return ids;
}

std::vector<std::string> serve_args(const fake_mturk::FakeMturk& fake, const std::string& more) {
  std::string sets =
      "admin.token=" + admin + ",mturk.endpoint=" + fake.endpoint() + ",mturk.poll_s=0.2";
  if (!more.empty()) sets += "," + more;
  return {"--study", "--set", sets};
}

}  // namespace

TEST_CASE(
    "invented visits: another study's HIT refused, an assignment MTurk never handed out held in "
    "checking then refused, nothing of them logged",
    "[mturk][trust]") {
  use_fake_credentials();
  fake_mturk::FakeMturk fake;
  const fs::path dir = fresh_dir("trust-visit");
  const fs::path db = dir / "study.db";
  const std::string ours = post_hits(fake, dir, db, 3).at(0);
  const std::string theirs = post_hits(fake, dir, dir / "other-study.db", 2).at(0);
  // Another study's worker, whose page names that study's HIT.
  const std::string other = fake.accept(theirs, "OTHERW");
  ServerProcess server(db, serve_args(fake, ""));

  {  // Another study's HIT (a real assignment of it, even): refused at once.
    Client c(server.port(), page("OTHERW", other, theirs));
    const nlohmann::json e = until_phase_or_error(c, "lobby");
    REQUIRE(e.is_object());
    CHECK(e["type"] == "error");
    CHECK(e["code"] == "unknown_hit");
  }
  {  // A HIT nobody posted.
    Client c(server.port(), page("ATTACKER", "MADEUP0", "3XNOTAHIT"));
    CHECK(until_phase_or_error(c, "lobby")["code"] == "unknown_hit");
  }
  {  // Our HIT, an assignment MTurk never handed out: checking, then refused.
    Client c(server.port(), page("ATTACKER", "MADEUP1", ours));
    const nlohmann::json checking = until_phase_or_error(c, "checking");
    REQUIRE(checking.is_object());
    CHECK(checking["phase"] == "checking");
    const nlohmann::json e = until_phase_or_error(c, "lobby");
    REQUIRE(e.is_object());
    CHECK(e["code"] == "not_accepted");
  }
  // A real worker accepts on MTurk and opens the page: let in.
  const std::string real = fake.accept(ours, "REALW");
  Client w(server.port(), page("REALW", real, ours));
  REQUIRE(until_phase_or_error(w, "lobby", 10000ms)["phase"] == "lobby");
  // Invented assignments beside it find no place MTurk counted: none reaches the lobby.
  for (int i = 0; i < 4; ++i) {
    Client c(server.port(),
             page("SYBIL" + std::to_string(i), "MADEUP" + std::to_string(10 + i), ours));
    const nlohmann::json m = until_phase_or_error(c, "lobby");
    REQUIRE(m.is_object());
    INFO(m.dump());
    CHECK(m["type"] == "error");  // not_accepted, or too_many_members from this address
  }
  const nlohmann::json health = nlohmann::json::parse(body_of(get(server.port(), "/api/health")));
  CHECK(health["study"]["assignments"]["lobby"] == 1);
  w.send(R"({"type":"ping"})");
  CHECK(server.stop(SIGTERM) == 0);
  Db d(db);
  CHECK(d.scalar("SELECT COUNT(*) FROM assignments") == 1);
  CHECK(d.text("SELECT assignment FROM assignments") == real);
  CHECK(d.scalar("SELECT COUNT(*) FROM phases WHERE assignment <> '" + real + "'") == 0);
}

TEST_CASE(
    "hits pay: only the study's HITs, MTurk's WorkerId must be the log's, a repeat or a banned "
    "worker is not paid, and another study's HIT is never touched",
    "[mturk][trust]") {
  use_fake_credentials();
  fake_mturk::FakeMturk fake;
  const fs::path dir = fresh_dir("trust-pay");
  const fs::path db = dir / "study.db";
  const std::vector<std::string> ours = post_hits(fake, dir, db, 6);  // one HIT of 6
  const std::string h = ours.at(0);
  const std::string h2 = post_hits(fake, dir, db, 3).at(0);  // a second HIT of ours
  const std::string theirs = post_hits(fake, dir, dir / "other-study.db", 2).at(0);
  // MTurk's side: who really accepted and submitted.
  const std::string honest = fake.accept(h, "W1");
  const std::string renamed = fake.accept(h2, "W1");  // W1 again, typing another workerId
  const std::string first = fake.accept(h, "W2");
  std::this_thread::sleep_for(1100ms);  // MTurk's AcceptTime tells them apart (whole seconds)
  const std::string again = fake.accept(h2, "W2");
  const std::string banned = fake.accept(h, "W7");
  const std::string o1 = fake.accept(theirs, "O1"), o2 = fake.accept(theirs, "O2");
  for (const auto& a : {honest, renamed, first, again, banned, o1, o2}) fake.submit(a);
  {
    // The log: each flew a whole run with attention. The renamed one said it
    // was W1X; W2's second assignment got past the lobby (the same name);
    // W7 is banned; a visit named the other study's HIT with O1's assignment.
    Store store(db);
    const double t0 = 1.7e9;
    const std::int64_t run = store.begin_run({"figure-of-eight", "borda", "{}", 1, "live"});
    std::int64_t member = 0;
    for (const auto& [a, w, hit] :
         {std::tuple{honest, "W1", h}, std::tuple{renamed, "W1X", h2}, std::tuple{first, "W2", h},
          std::tuple{again, "W2", h2}, std::tuple{banned, "W7", h}, std::tuple{o1, "O1", theirs}}) {
      ++member;
      store.append(rows::AssignmentSeen{a, w, hit, "", t0, "lobby", "C", 0.5, 0.1, 10, 0.6});
      store.append(rows::PhaseChange{a, t0, "lobby", "accepted", ""});
      store.append(rows::PhaseChange{a, t0 + 60, "flying", "start_ready", ""});
      store.append(rows::AssignmentRun{a, run, member});
      for (int i = 0; i < 30; ++i)
        store.vote(run, 1.0 + i * 4.0, member, crowddrone::agg::Action::left, true, "");
      store.append(rows::PhaseChange{a, t0 + 180, "done", "plan_done", "completed"});
      store.append(rows::Seen{a, t0 + 180});
    }
    store.append(rows::Ban{"W7", t0 + 200, "abuse"});
    REQUIRE(store.flush());
  }
  const std::vector<std::string> common = {"--db", db.string(), "--endpoint", fake.endpoint()};
  std::vector<std::string> pay = {"pay", "--yes", "--not-participated", "reject"};
  pay.insert(pay.end(), common.begin(), common.end());
  const Ran r = hits(dir, pay);
  INFO(r.out << r.err);
  CHECK(r.status == 0);
  std::map<std::string, std::string> status;
  for (const auto& a : fake.assignments()) status[a.id] = a.status;
  CHECK(status[honest] == "Approved");
  CHECK(status[first] == "Approved");
  CHECK(status[renamed] == "Submitted");  // listed, never approved nor rejected
  CHECK(status[again] == "Submitted");
  CHECK(status[banned] == "Submitted");
  CHECK(status[o1] == "Submitted");  // the other study's: never touched
  CHECK(status[o2] == "Submitted");
  std::set<std::string> bonused;
  for (const auto& b : fake.bonuses()) bonused.insert(b.assignment);
  CHECK(bonused == std::set<std::string>{honest, first});  // waiting pay: the paid ones only
  CHECK(r.err.find("worker_mismatch") != std::string::npos);
  Db d(db);
  CHECK(d.text("SELECT reason FROM pay_refusals WHERE assignment = '" + renamed + "'") ==
        "worker_mismatch");
  CHECK(d.text("SELECT mturk_worker FROM pay_refusals WHERE assignment = '" + renamed + "'") ==
        "W1");
  CHECK(d.text("SELECT reason FROM pay_refusals WHERE assignment = '" + again + "'") == "repeat");
  CHECK(d.text("SELECT reason FROM pay_refusals WHERE assignment = '" + banned + "'") == "banned");
  CHECK(d.scalar("SELECT COUNT(*) FROM payments WHERE assignment IN ('" + o1 + "', '" + o2 +
                 "')") == 0);
  CHECK(d.scalar("SELECT COUNT(*) FROM mturk_calls WHERE operation = 'ListAssignmentsForHIT' "
                 "AND request LIKE '%" +
                 theirs + "%'") == 0);
}

TEST_CASE(
    "the recruiter counts what MTurk counts: invented arrivals neither fill the lobby nor "
    "spend the budget",
    "[mturk][trust]") {
  use_fake_credentials();
  fake_mturk::FakeMturk fake;
  const fs::path dir = fresh_dir("trust-recruit");
  ServerProcess server(
      dir / "r.db",
      {"--study", "--recruit", "--set",
       "study.lobby_target=3,mturk.margin=0,mturk.batch=3,mturk.max_open_hits=1,mturk.poll_s=0.2,"
       "mturk.url=https://study.example/,mturk.budget_usd=100,mturk.endpoint=" +
           fake.endpoint()});
  std::string hit;
  for (int i = 0; i < 100 && hit.empty(); ++i) {
    std::this_thread::sleep_for(100ms);
    if (!fake.hits().empty()) hit = fake.hits()[0].id;
  }
  REQUIRE(!hit.empty());
  // Six invented assignments of the posted HIT, from six addresses' worth of
  // names (the members-per-minute cap aside), that ping and wait.
  std::vector<std::unique_ptr<Client>> pages;
  for (int i = 0; i < 6; ++i)
    pages.push_back(std::make_unique<Client>(
        server.port(), page("FAKE" + std::to_string(i), "INVENTED" + std::to_string(i), hit)));
  std::this_thread::sleep_for(2s);
  for (auto& p : pages) {
    boost::system::error_code ec;
    p->ws.write(net::buffer(std::string(R"({"type":"ping"})")), ec);
  }
  std::this_thread::sleep_for(1s);
  // Not full: the HIT is still open, nothing more posted or spent.
  const auto now = fake.hits();
  REQUIRE(now.size() == 1);
  CHECK(now[0].status == "Assignable");
  const nlohmann::json health = nlohmann::json::parse(body_of(get(server.port(), "/api/health")));
  CHECK(health["recruit"]["hits_expired"] == 0);
  CHECK(health["recruit"]["hits_posted"] == 1);
  CHECK(health["study"]["assignments"].value("lobby", 0) == 0);
  CHECK(server.stop(SIGTERM) == 0);
  Db d(dir / "r.db");
  CHECK(d.scalar("SELECT COUNT(*) FROM assignments") == 0);
  CHECK(d.scalar("SELECT COUNT(*) FROM hits WHERE expired_at IS NOT NULL") == 0);
}
