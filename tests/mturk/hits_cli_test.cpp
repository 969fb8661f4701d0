// `crowddrone hits` and `serve --study --recruit` as their users run them:
// the real binary against the MTurk test double over loopback HTTP, the
// study's log in a real SQLite file. hits pay is run twice, and again after
// a SIGKILL between its record and MTurk's answer: nobody is paid twice.
#include <signal.h>
#include <spawn.h>
#include <stdlib.h>
#include <sys/wait.h>

#include <set>
#include <thread>

#include "server/store/store.hpp"
#include "tests/mturk/fake_mturk.hpp"
#include "tests/mturk/hits_support.hpp"
#include "tests/support/eventually.hpp"
#include "tests/support/loopback.hpp"
#include "tests/support/server_process.hpp"

using namespace loopback;
using namespace hits_support;
using crowddrone::server::Store;
namespace rows = crowddrone::server::rows;

namespace {

// A1 (W1) waited 120 s, then flew 120 s voting every 5 s: it took part. A2
// (W2) waited 60 s and went away. VICTIM's assignment was only typed into a
// page's URL: MTurk has no such assignment.
void seed_log(const fs::path& db, const std::string& hit, const std::string& a1,
              const std::string& a2) {
  Store store(db);
  const double t0 = 1.7e9;
  const std::int64_t run = store.begin_run({"figure-of-eight", "borda", "{}", 1, "live"});
  for (const auto& [a, w] :
       {std::pair{a1, "W1"}, std::pair{a2, "W2"}, std::pair{std::string("AFAKE"), "VICTIM"}})
    store.append(rows::AssignmentSeen{a, w, hit, "", t0, "lobby", "CODE-" + a, 0.5, 0.1, 0, 0.6});
  store.append(rows::PhaseChange{a1, t0, "lobby", "accepted", ""});
  store.append(rows::PhaseChange{a1, t0 + 120, "flying", "start_ready", ""});
  store.append(rows::AssignmentRun{a1, run, 1});
  for (int i = 0; i < 24; ++i)
    store.vote(run, 1.0 + i * 5.0, 1, crowddrone::agg::Action::forward, true, "");
  store.append(rows::PhaseChange{a1, t0 + 240, "done", "plan_done", "completed"});
  store.append(rows::Seen{a1, t0 + 240});
  store.append(rows::PhaseChange{a2, t0, "lobby", "accepted", ""});
  store.append(rows::PhaseChange{a2, t0 + 60, "dropped", "away_too_long", "dropped"});
  store.append(rows::Seen{a2, t0 + 60});
  store.append(rows::PhaseChange{"AFAKE", t0, "lobby", "accepted", ""});
  store.append(rows::Seen{"AFAKE", t0 + 30});
  REQUIRE(store.flush());
}

std::string payment_state(const fs::path& db, const std::string& assignment,
                          const std::string& kind) {
  Db d(db);
  return d.text("SELECT IFNULL(MAX(state), '') FROM payments WHERE assignment = '" + assignment +
                "' AND kind = '" + kind + "'");
}

}  // namespace

TEST_CASE("hits create posts the study's page, and hits pay pays everyone once, even after a crash",
          "[mturk][cli]") {
  use_fake_credentials();
  fake_mturk::FakeMturk fake;
  const fs::path dir = fresh_dir("hits-pay");
  const fs::path db = dir / "study.db";
  const std::vector<std::string> common = {"--db", db.string(), "--endpoint", fake.endpoint()};
  auto with = [&](std::vector<std::string> a) {
    a.insert(a.end(), common.begin(), common.end());
    return a;
  };

  // 3 workers: one HIT of 3 assignments whose ExternalQuestion opens the page.
  Ran r = hits(dir, with({"create", "--url", "https://study.example/", "--count", "3", "--reward",
                          "0.50", "--duration", "30m", "--lifetime", "1h"}));
  INFO(r.out << r.err);
  REQUIRE(r.status == 0);
  const auto posted = fake.hits();
  REQUIRE(posted.size() == 1);
  CHECK(posted[0].max_assignments == 3);
  CHECK(posted[0].reward == "0.50");
  CHECK(posted[0].duration_s == 1800);
  CHECK(posted[0].question.find("<ExternalURL>https://study.example/</ExternalURL>") !=
        std::string::npos);
  CHECK(r.out.find("HIT " + posted[0].id) != std::string::npos);
  {
    Db d(db);
    CHECK(d.scalar("SELECT COUNT(*) FROM hits WHERE source = 'hits create' AND assignments = 3") ==
          1);
    CHECK(d.scalar("SELECT COUNT(*) FROM mturk_calls WHERE operation = 'CreateHIT'") == 1);
  }
  // 12 workers: split so that no HIT has 10 or more (MTurk's fee doubles there).
  r = hits(dir, with({"create", "--url", "https://study.example/", "--count", "12"}));
  REQUIRE(r.status == 0);
  REQUIRE(fake.hits().size() == 3);
  CHECK(fake.hits()[1].max_assignments + fake.hits()[2].max_assignments == 12);
  CHECK(fake.hits()[1].max_assignments < 10);

  const std::string hit = posted[0].id;
  const std::string a1 = fake.accept(hit, "W1"), a2 = fake.accept(hit, "W2"),
                    a3 = fake.accept(hit, "W3");
  for (const auto& a : {a1, a2, a3}) fake.submit(a);
  seed_log(db, hit, a1, a2);

  r = hits(dir, with({"review"}));
  REQUIRE(r.status == 0);
  CHECK(r.out.find(a1) != std::string::npos);
  CHECK(r.out.find("completed") != std::string::npos);
  CHECK(r.out.find("AFAKE") == std::string::npos);         // not MTurk's: never listed
  CHECK(r.out.find("(not in log)") != std::string::npos);  // A3 never opened the page

  r = hits(dir, with({"pay", "--dry-run"}));
  REQUIRE(r.status == 0);
  CHECK(r.out.find("3 payments to make, $0.30 in bonuses") != std::string::npos);
  CHECK(fake.calls()["ApproveAssignment"] == 0);
  CHECK(fake.bonuses().empty());

  // A crash while approving: MTurk approved A1, the answer never came.
  fake.stall_next("ApproveAssignment", /*apply=*/true);
  const pid_t approving = start(dir, with({"pay", "--yes"}));
  // Killed once MTurk has applied the approval (its answer stalled).
  const auto approved = [&] {
    for (const auto& x : fake.assignments())
      if (x.id == a1 && x.status == "Approved") return true;
    return false;
  };
  REQUIRE(crowddrone::test::eventually(approved, 10s, 50ms));
  ::kill(approving, SIGKILL);
  CHECK(finish(dir, approving).status == 128 + SIGKILL);
  CHECK(payment_state(db, a1, "approve") == "requested");
  fake.release_stalls();

  // A crash between the record and MTurk's answer: the bonus went through, the answer never came.
  fake.stall_next("SendBonus", /*apply=*/true);
  const pid_t crashing = start(dir, with({"pay", "--yes"}));
  REQUIRE(crowddrone::test::eventually([&] { return !fake.bonuses().empty(); }, 10s, 50ms));
  REQUIRE(fake.bonuses().size() == 1);
  ::kill(crashing, SIGKILL);
  CHECK(finish(dir, crashing).status == 128 + SIGKILL);
  CHECK(payment_state(db, a1, "waiting") == "requested");
  CHECK(payment_state(db, a1, "approve") == "done");  // settled from MTurk's status, not re-sent
  CHECK(fake.calls()["ApproveAssignment"] == 1);
  fake.release_stalls();

  // Again: the same token is refused by MTurk, so A1's waiting pay is not sent twice.
  r = hits(dir, with({"pay", "--yes"}));
  INFO(r.out << r.err);
  CHECK(r.status == 0);
  CHECK(payment_state(db, a1, "waiting") == "done");
  std::map<std::string, int> bonuses;
  for (const auto& b : fake.bonuses()) ++bonuses[b.assignment];
  CHECK(bonuses == std::map<std::string, int>{{a1, 1}, {a2, 1}});
  std::map<std::string, std::string> status;
  for (const auto& a : fake.assignments()) status[a.id] = a.status;
  CHECK(status[a1] == "Approved");
  CHECK(status[a2] == "Submitted");  // did not take part: left for review (the default)
  CHECK(status[a3] == "Submitted");

  // A third time: nothing left to pay.
  const int sent = fake.calls()["SendBonus"];
  r = hits(dir, with({"pay", "--yes"}));
  CHECK(r.status == 0);
  CHECK(r.out.find(" 0 payments to make") != std::string::npos);
  CHECK(fake.calls()["SendBonus"] == sent);
  // Rejecting who did not take part, with the reason; still no new bonus.
  r = hits(dir, with({"pay", "--yes", "--not-participated", "reject", "--reason", "no flight"}));
  CHECK(r.status == 0);
  for (const auto& a : fake.assignments()) status[a.id] = a.status;
  CHECK(status[a2] == "Rejected");
  CHECK(status[a3] == "Rejected");
  CHECK(fake.bonuses().size() == 2);
  {
    Db d(db);
    CHECK(d.scalar("SELECT COUNT(*) FROM payments WHERE state <> 'done'") == 0);
    CHECK(d.scalar("SELECT COUNT(*) FROM payments WHERE kind = 'waiting'") == 2);
  }

  // Block a worker: on MTurk and in the lobby's bans. Expire, list.
  r = hits(dir, with({"block", "--worker", "W3", "--reason", "spam", "--yes"}));
  CHECK(r.status == 0);
  REQUIRE(fake.blocks().size() == 1);
  CHECK(Db(db).scalar("SELECT COUNT(*) FROM bans WHERE worker = 'W3'") == 1);
  r = hits(dir, with({"notify", "--workers", "W1,W3", "--subject", "Again", "--message", "Fly"}));
  CHECK(r.status == 1);  // W3 is blocked: told, not hidden
  CHECK(r.out.find("1 of 2 workers notified") != std::string::npos);
  r = hits(dir, with({"expire", "--all"}));
  CHECK(r.status == 0);
  for (const auto& h : fake.hits()) CHECK(h.status != "Assignable");
  r = hits(dir, with({"list"}));
  CHECK(r.status == 0);
  CHECK(r.out.find(hit) != std::string::npos);
  r = hits(dir, with({"balance"}));
  CHECK(r.status == 0);
  CHECK(r.out.find("available $") != std::string::npos);

  // --exclude-previous: the workers MTurk lists on the database's HITs get the
  // participants' qualification, the new HIT requires that it does not exist,
  // so they cannot take part twice. A workerId only typed into a URL (VICTIM)
  // is not theirs to keep out.
  r = hits(dir, with({"create", "--url", "https://study.example/", "--count", "2",
                      "--exclude-previous"}));
  REQUIRE(r.status == 0);
  CHECK(r.out.find("Excluding 3 earlier participants") != std::string::npos);
  const auto last = fake.hits().back();
  CHECK(last.qualification_requirements.dump().find("DoesNotExist") != std::string::npos);
  CHECK_THROWS(fake.accept(last.id, "W1"));
  CHECK_THROWS(fake.accept(last.id, "W2"));
  CHECK_NOTHROW(fake.accept(last.id, "W7"));
  CHECK_NOTHROW(fake.accept(last.id, "VICTIM"));
}

TEST_CASE("hits: credentials from a profile file, a wrong secret's clear error, usage errors",
          "[mturk][cli]") {
  fake_mturk::FakeMturk fake;
  const fs::path dir = fresh_dir("hits-credentials");
  const std::vector<std::string> balance = {"balance", "--db", (dir / "c.db").string(),
                                            "--endpoint", fake.endpoint()};
  const std::string wrong = "wrong-secret-0123456789";
  use_fake_credentials();
  ::setenv("AWS_SECRET_ACCESS_KEY", wrong.c_str(), 1);
  Ran r = hits(dir, balance);
  CHECK(r.status == 1);
  CHECK(r.err.find("InvalidSignatureException") != std::string::npos);
  CHECK(r.err.find("check the access key and secret") != std::string::npos);
  CHECK(r.err.find(wrong) == std::string::npos);
  CHECK(Db(dir / "c.db")
            .scalar("SELECT COUNT(*) FROM mturk_calls WHERE error = "
                    "'InvalidSignatureException' AND request NOT LIKE '%wrong%'") == 1);

  ::unsetenv("AWS_ACCESS_KEY_ID");
  ::unsetenv("AWS_SECRET_ACCESS_KEY");
  const fs::path file = dir / "credentials";
  std::ofstream(file) << "[default]\naws_access_key_id = AKIDNOTTHIS\naws_secret_access_key = x\n"
                         "[study]\naws_access_key_id = "
                      << fake_options.access_key_id
                      << "\naws_secret_access_key = " << fake_options.secret_access_key << "\n";
  ::setenv("AWS_SHARED_CREDENTIALS_FILE", file.c_str(), 1);
  std::vector<std::string> with_profile = balance;
  with_profile.insert(with_profile.end(), {"--profile", "study"});
  r = hits(dir, with_profile);
  INFO(r.err);
  CHECK(r.status == 0);
  CHECK(r.out.find("available $") != std::string::npos);
  r = hits(dir, balance);  // the default profile's key is unknown to the double
  CHECK(r.status == 1);
  CHECK(r.err.find("UnrecognizedClientException") != std::string::npos);
  ::unsetenv("AWS_SHARED_CREDENTIALS_FILE");

  use_fake_credentials();
  CHECK(hits(dir, {"create", "--count", "2", "--endpoint", fake.endpoint()}).status == 2);
  CHECK(hits(dir, {"balance", "--endpoint", "http://example.com"}).err.find("loopback") !=
        std::string::npos);
  CHECK(hits(dir, {"frobnicate"}).status == 2);
  CHECK(hits(dir, {"pay", "--help"}).out.find("--dry-run") != std::string::npos);
  CHECK(fake.hits().empty());
}

TEST_CASE("serve --study --recruit fills the lobby, then expires its HITs, within the budget",
          "[mturk][recruit]") {
  use_fake_credentials();
  fake_mturk::FakeMturk fake;
  const fs::path dir = fresh_dir("recruit");
  const std::string sets =
      "study.lobby_target=3,mturk.margin=1,mturk.batch=2,mturk.poll_s=0.2,"
      "mturk.url=https://study.example/,mturk.endpoint=" +
      fake.endpoint() + ",mturk.budget_usd=100";
  ServerProcess server(dir / "r.db", {"--study", "--recruit", "--set", sets});

  // Simulated workers: accept a HIT on MTurk's side, open the page with MTurk's parameters.
  std::vector<std::unique_ptr<Client>> pages;
  std::set<std::string> taken;
  int n = 0;
  for (int round = 0; round < 100 && pages.size() < 3; ++round) {
    for (const auto& h : fake.hits()) {
      if (h.status != "Assignable" || pages.size() >= 3 || taken.count(h.id) > 0) continue;
      const std::string worker = "RW" + std::to_string(++n);
      const std::string a = fake.accept(h.id, worker);
      taken.insert(h.id);  // one worker per HIT per round: the lobby grows step by step
      pages.push_back(std::make_unique<Client>(
          server.port(), "/ws?workerId=" + worker + "&assignmentId=" + a + "&hitId=" + h.id +
                             "&turkSubmitTo=https%3A%2F%2Fworkersandbox.mturk.com"));
      CHECK(pages.back()->until("welcome").is_object());
    }
    taken.clear();
    std::this_thread::sleep_for(100ms);
  }
  REQUIRE(pages.size() == 3);
  // Full: every open HIT expired, and no more are posted.
  bool all_expired = false;
  for (int i = 0; i < 100 && !all_expired; ++i) {
    std::this_thread::sleep_for(100ms);
    all_expired = true;
    for (const auto& h : fake.hits()) all_expired = all_expired && h.status != "Assignable";
  }
  CHECK(all_expired);
  const std::size_t hits_now = fake.hits().size();
  int offered = 0;
  for (const auto& h : fake.hits()) offered += h.max_assignments;
  CHECK(offered <= 3 + 1 + 2);  // the target, the margin, at most one batch too many
  std::this_thread::sleep_for(1s);
  CHECK(fake.hits().size() == hits_now);
  const nlohmann::json health = nlohmann::json::parse(body_of(get(server.port(), "/api/health")));
  CHECK(health["study"]["assignments"]["lobby"] == 3);
  CHECK(health["recruit"]["hits_posted"] == static_cast<int>(hits_now));
  CHECK(health["recruit"]["hits_expired"].get<int>() >= 1);
  CHECK(server.stop(SIGTERM) == 0);
  Db d(dir / "r.db");
  CHECK(d.scalar("SELECT COUNT(*) FROM hits WHERE source = 'recruit'") ==
        static_cast<double>(hits_now));
  CHECK(d.scalar("SELECT COUNT(*) FROM hits WHERE expired_at IS NOT NULL") >= 1);
  CHECK(d.scalar("SELECT COUNT(*) FROM mturk_calls WHERE operation = 'CreateHIT'") ==
        static_cast<double>(hits_now));

  // A budget of $1.30 at $0.50 a worker: one HIT of 2 ($1.20 with the fee), then no more.
  fake_mturk::FakeMturk poor;
  const std::string tight =
      "study.lobby_target=5,mturk.batch=2,mturk.poll_s=0.1,"
      "mturk.url=https://study.example/,mturk.endpoint=" +
      poor.endpoint() + ",mturk.budget_usd=1.3";
  ServerProcess budgeted(dir / "b.db", {"--study", "--recruit", "--set", tight});
  std::this_thread::sleep_for(1500ms);
  CHECK(poor.hits().size() == 1);
  const nlohmann::json h2 = nlohmann::json::parse(body_of(get(budgeted.port(), "/api/health")));
  CHECK(h2["recruit"]["committed_usd"].get<double>() <= 1.3);
  // An API error does not stop the study: the next wake tries again.
  poor.fail_next("GetHIT", 3, "ServiceFault", 500);
  std::this_thread::sleep_for(1500ms);
  CHECK(status_of(get(budgeted.port(), "/api/health")) == 200);
  CHECK(budgeted.stop(SIGTERM) == 0);
}
