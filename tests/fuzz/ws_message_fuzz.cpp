// The worker WebSocket's messages (server/live/protocol.hpp): parse_client
// and parse_admin_auth on any frame. The first byte is the frame's kind (its
// lowest bit: 0 text, 1 binary; the seeds start with a space, a text frame),
// the rest its payload.
//
// Checked: neither parser throws; a binary frame is never a message; a
// message is what the frame's JSON says; a refusal carries one of the
// documented codes and encodes (as the server sends it) to JSON that reads
// back as that error; a dashboard's token is the string the frame held.
#include <cstdint>
#include <nlohmann/json.hpp>
#include <set>
#include <string>
#include <string_view>

#include "server/live/protocol.hpp"
#include "tests/fuzz/check.hpp"

namespace protocol = crowddrone::server::protocol;

namespace {

void check_reply(const protocol::Error& e) {
  const nlohmann::json j = nlohmann::json::parse(protocol::encode(e));
  FUZZ_CHECK(j.at("type") == "error" && j.at("code") == e.code && j.at("message") == e.message,
             "an error reply does not read back as itself");
}

void check_client(std::string_view payload, bool is_text) {
  static const std::set<std::string> codes = {"bad_message", "bad_json",  "unknown_type",
                                              "bad_vote",    "bad_alert", "bad_video"};
  const auto parsed = protocol::parse_client(payload, is_text);
  if (const auto* e = std::get_if<protocol::Error>(&parsed)) {
    FUZZ_CHECK(codes.count(e->code) == 1, "parse_client: an undocumented error code");
    check_reply(*e);
    return;
  }
  FUZZ_CHECK(is_text, "parse_client: a binary frame became a message");
  const nlohmann::json j = nlohmann::json::parse(payload);  // it was a JSON object
  const auto& m = std::get<protocol::ClientMessage>(parsed);
  if (const auto* v = std::get_if<protocol::Vote>(&m)) {
    FUZZ_CHECK(j.at("type") == "vote" && j.at("action") == crowddrone::agg::to_string(v->action),
               "parse_client: a vote for another action");
    const auto ack = nlohmann::json::parse(protocol::encode(protocol::VoteAck{v->action}));
    FUZZ_CHECK(ack.at("action") == j.at("action"), "vote_ack: another action");
  } else if (const auto* p = std::get_if<protocol::Ping>(&m)) {
    FUZZ_CHECK(j.at("type") == "ping", "parse_client: a ping of another type");
    FUZZ_CHECK(!p->video || (p->video->p50_ms >= 0 && p->video->p95_ms >= 0 && p->video->fps >= 0 &&
                             p->video->frames >= 0),
               "parse_client: a ping's video out of range");
    FUZZ_CHECK(p->alert.has_value() == j.contains("alert") &&
                   (!p->alert || j.at("alert") == (*p->alert ? "on" : "off")),
               "parse_client: a ping's alert is not what it said");
  } else if (std::holds_alternative<protocol::Handoff>(m)) {
    FUZZ_CHECK(j.at("type") == "handoff", "parse_client: a handoff of another type");
  } else {
    FUZZ_CHECK(j.at("type") == "ready", "parse_client: a ready of another type");
  }
}

void check_admin_auth(std::string_view payload, bool is_text) {
  const auto parsed = protocol::parse_admin_auth(payload, is_text);
  if (const auto* e = std::get_if<protocol::Error>(&parsed)) {
    FUZZ_CHECK(e->code == "unauthorized", "parse_admin_auth: a code other than unauthorized");
    check_reply(*e);
    return;
  }
  FUZZ_CHECK(is_text, "parse_admin_auth: a binary frame authenticated");
  const nlohmann::json j = nlohmann::json::parse(payload);
  FUZZ_CHECK(
      j.at("type") == "auth" && j.at("token") == std::get<protocol::AdminAuthMessage>(parsed).token,
      "parse_admin_auth: a token other than the frame's");
}

}  // namespace

extern "C" int LLVMFuzzerTestOneInput(const std::uint8_t* data, std::size_t size) {
  if (size == 0) return 0;
  const bool is_text = (data[0] & 1) == 0;
  const std::string_view payload(reinterpret_cast<const char*>(data) + 1, size - 1);
  check_client(payload, is_text);
  check_admin_auth(payload, is_text);
  return 0;
}
