// The worker protocol without a socket: every message parsed and encoded,
// every error reply with its code.
#include <catch2/catch.hpp>
#include <nlohmann/json.hpp>

#include "server/live/protocol.hpp"

using namespace crowddrone;
using namespace crowddrone::server::protocol;
using nlohmann::json;

namespace {
// The error a payload is answered with ("" when it parses).
std::string error_code(std::string_view payload, bool is_text = true) {
  auto r = parse_client(payload, is_text);
  const auto* e = std::get_if<Error>(&r);
  return e != nullptr ? e->code : "";
}
}  // namespace

TEST_CASE("votes and pings parse", "[protocol]") {
  for (agg::Action a : agg::all_actions) {
    auto r =
        parse_client(R"({"type":"vote","action":")" + std::string(agg::to_string(a)) + "\"}", true);
    REQUIRE(std::holds_alternative<ClientMessage>(r));
    const auto& m = std::get<ClientMessage>(r);
    REQUIRE(std::holds_alternative<Vote>(m));
    CHECK(std::get<Vote>(m).action == a);
  }
  auto p = parse_client(R"({"type":"ping","extra":[1,2]})", true);
  REQUIRE(std::holds_alternative<ClientMessage>(p));
  CHECK(std::holds_alternative<Ping>(std::get<ClientMessage>(p)));
  const auto ready = parse_client(R"({"type":"ready"})", true);
  REQUIRE(std::holds_alternative<ClientMessage>(ready));
  CHECK(std::holds_alternative<Ready>(std::get<ClientMessage>(ready)));
}

TEST_CASE("every bad message gets its error reply", "[protocol]") {
  CHECK(error_code(R"({"type":"vote","action":"forward"})", false) == "bad_message");
  CHECK(error_code("not json") == "bad_json");
  CHECK(error_code("[1,2,3]") == "bad_json");
  CHECK(error_code("\"vote\"") == "bad_json");
  CHECK(error_code("") == "bad_json");
  CHECK(error_code("{}") == "bad_message");
  CHECK(error_code(R"({"type":7})") == "bad_message");
  CHECK(error_code(R"({"type":"dance"})") == "unknown_type");
  CHECK(error_code(R"({"type":"vote"})") == "bad_vote");
  CHECK(error_code(R"({"type":"vote","action":"up"})") == "bad_vote");
  CHECK(error_code(R"({"type":"vote","action":3})") == "bad_vote");
  CHECK(error_code(R"({"type":"vote","action":null})") == "bad_vote");
  CHECK(error_code(R"({"type":"vote","action":"forward"})").empty());

  auto unknown = std::get<Error>(parse_client(R"({"type":"dance"})", true));
  CHECK(unknown.message == "unknown message type 'dance' (expected vote, ping, ready or handoff)");
  // Replies are JSON with the code and the message.
  const json e = json::parse(encode(unknown));
  CHECK(e == json{{"type", "error"}, {"code", "unknown_type"}, {"message", unknown.message}});
  CHECK(json::parse(encode(rate_limited()))["code"] == "rate_limited");
  CHECK(json::parse(encode(not_joined()))["code"] == "not_joined");
  // A hostile type name is quoted inside valid JSON, never spliced.
  auto quote = std::get<Error>(parse_client(R"({"type":"\"},{\"x"})", true));
  CHECK(json::parse(encode(quote))["message"] ==
        "unknown message type '\"},{\"x' (expected vote, ping, ready or handoff)");
}

TEST_CASE("server messages encode as docs/PROTOCOL.md documents them", "[protocol]") {
  Welcome w;
  w.id = 7;
  w.scenario = "figure-of-eight";
  CHECK(json::parse(encode(w)) == json{{"type", "welcome"},
                                       {"id", 7},
                                       {"scenario", "figure-of-eight"},
                                       {"stream", "/stream.mjpg"},
                                       {"mode", "demo"}});
  w.id.reset();
  w.mode = "study";
  w.token = "123.abc";
  CHECK(json::parse(encode(w)) == json{{"type", "welcome"},
                                       {"id", nullptr},
                                       {"scenario", "figure-of-eight"},
                                       {"stream", "/stream.mjpg"},
                                       {"mode", "study"},
                                       {"token", "123.abc"}});
  namespace study = crowddrone::server::study;
  study::PhaseView pv;
  pv.phase = study::Phase::done;
  pv.exit = study::ExitStatus::completed;
  pv.code = "C0DE";
  pv.submit_to = "https://www.mturk.com/mturk/externalSubmit";
  pv.run = study::PhaseView::Run{1, 2, "figure-of-eight", "mob", 3.5};
  const json phase = json::parse(encode(pv));
  CHECK(phase["type"] == "phase");
  CHECK(phase["phase"] == "done");
  CHECK(phase["exit"] == "completed");
  CHECK(phase["code"] == "C0DE");
  CHECK(phase["run"] == json{{"index", 1},
                             {"of", 2},
                             {"scenario", "figure-of-eight"},
                             {"aggregator", "mob"},
                             {"remaining_s", 3.5}});
  CHECK(phase["respond_within_s"].is_null());
  CHECK(json::parse(encode(VoteAck{agg::Action::left})) ==
        json{{"type", "vote_ack"}, {"action", "left"}});
  CHECK(json::parse(encode(Pong{1766551234567.5})) ==
        json{{"type", "pong"}, {"t", 1766551234567.5}});
}

TEST_CASE("the state is one message for all, and 'you' is a message of its own", "[protocol]") {
  State s;
  s.t_s = 12.34567;
  s.position_m = {1.5, -2.0, 1.3};
  s.yaw_rad = 0.25;
  s.executing = agg::Decision{1, -1};
  s.crowd = 3;
  s.tallies = {2, 0, 1, 0};
  s.leader = 4;
  s.scenario = "figure-of-eight";
  s.rings_passed = 2;
  s.next_ring = 5;
  s.distance_m = 1.23456;
  s.walls = 0;
  s.collisions = 1;
  const json js = json::parse(encode(s));
  CHECK(js["type"] == "state");
  CHECK(js["t"] == 12.346);
  CHECK(js["pose"] == json{{"x", 1.5}, {"y", -2.0}, {"z", 1.3}, {"yaw", 0.25}});
  CHECK(js["executing"] == json{{"linear", 1}, {"angular", -1}});
  CHECK(js["crowd"] == 3);
  CHECK(js["tallies"] == json{{"forward", 2}, {"backward", 0}, {"left", 1}, {"right", 0}});
  CHECK(js["leader"] == 4);
  CHECK(js["progress"]["next_ring"] == 5);
  CHECK(js["progress"]["distance_m"] == 1.23);
  CHECK_FALSE(js.contains("you"));  // nothing personal: the same bytes go to every worker

  You a;
  a.id = 4;
  a.last_vote = agg::Action::forward;
  a.weight = 0.512345;
  a.leader = true;
  CHECK(json::parse(encode(a)) == json{{"type", "you"},
                                       {"id", 4},
                                       {"last_vote", "forward"},
                                       {"weight", 0.5123},
                                       {"leader", true}});
  You b;
  b.id = 9;
  CHECK(
      json::parse(encode(b)) ==
      json{{"type", "you"}, {"id", 9}, {"last_vote", nullptr}, {"weight", 0.0}, {"leader", false}});
  // A change is what the weight shows at four decimals.
  CHECK(you_weight(0.512345) == 0.5123);
  You c = a;
  c.weight = you_weight(0.51234);
  a.weight = you_weight(a.weight);
  CHECK(a == c);
  c.weight = you_weight(0.5125);
  CHECK_FALSE(a == c);

  State empty;  // nothing executing, no leader, no rings
  const json je = json::parse(encode(empty));
  CHECK(je["executing"].is_null());
  CHECK(je["leader"].is_null());
  CHECK_FALSE(je["progress"].contains("next_ring"));
}

TEST_CASE("a dashboard's first message: the token, or unauthorized", "[protocol][admin]") {
  const auto token = [](std::string_view text, bool is_text = true) {
    const auto r = parse_admin_auth(text, is_text);
    if (const auto* m = std::get_if<AdminAuthMessage>(&r)) return m->token;
    CHECK(std::get<Error>(r).code == "unauthorized");
    return std::string("<refused>");
  };
  CHECK(token(R"({"type":"auth","token":"abc"})") == "abc");
  CHECK(token(R"({"token":"abc","type":"auth","extra":1})") == "abc");
  CHECK(token(R"({"type":"auth","token":""})").empty());  // empty: the gate says no
  CHECK(token(R"({"type":"auth","token":"abc"})", false) == "<refused>");
  CHECK(token("not json") == "<refused>");
  CHECK(token("[1,2]") == "<refused>");
  CHECK(token(R"({"type":"vote","token":"abc"})") == "<refused>");
  CHECK(token(R"({"type":7,"token":"abc"})") == "<refused>");
  CHECK(token(R"({"type":"auth","token":42})") == "<refused>");
  CHECK(token(R"({"type":"auth"})") == "<refused>");
}

TEST_CASE("a ping says what video the page showed, in range, or is refused", "[protocol]") {
  const auto ping = [](const std::string& text) {
    const auto parsed = parse_client(text, true);
    REQUIRE(std::holds_alternative<ClientMessage>(parsed));
    return std::get<Ping>(std::get<ClientMessage>(parsed));
  };
  const Ping p =
      ping(R"({"type":"ping","video":{"p50_ms":120,"p95_ms":310.5,"fps":24.5,"frames":49}})");
  REQUIRE(p.video);
  CHECK(p.video->p50_ms == 120);
  CHECK(p.video->p95_ms == 310.5);
  CHECK(p.video->fps == 24.5);
  CHECK(p.video->frames == 49);
  CHECK_FALSE(ping(R"({"type":"ping"})").video);
  const auto code = [](const std::string& text) {
    const auto parsed = parse_client(text, true);
    return std::holds_alternative<Error>(parsed) ? std::get<Error>(parsed).code : "";
  };
  CHECK(code(R"({"type":"ping","video":7})") == "bad_video");
  CHECK(code(R"({"type":"ping","video":{"p50_ms":-1,"p95_ms":1,"fps":1,"frames":1}})") ==
        "bad_video");
  CHECK(code(R"({"type":"ping","video":{"p50_ms":1,"p95_ms":1,"fps":1}})") == "bad_video");
  CHECK(code(R"({"type":"ping","video":{"p50_ms":"1","p95_ms":1,"fps":1,"frames":1}})") ==
        "bad_video");
  CHECK(code(R"({"type":"ping","video":{"p50_ms":1,"p95_ms":1,"fps":1,"frames":1e9}})") ==
        "bad_video");
}
