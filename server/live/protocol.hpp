// The worker WebSocket protocol (/ws): every message a worker's page sends or
// receives, as one typed definition each, encoded and parsed here alone with
// nlohmann-json. Pure functions, no sockets, so tests check every message and
// every error reply directly.
//
//   client -> server   {"type":"vote","action":"forward"}   {"type":"ping"}
//                      {"type":"ping","alert":"on"}   (study: the heartbeat, with whether
//                      the page's call alert can sound: "on" or "off")
//                      {"type":"ping","video":{"p50_ms":..,"p95_ms":..,"fps":..,"frames":..}}
//                      (the age of the frames the page showed since its last ping)
//                      {"type":"ready"}   (study: answers a call)
//                      {"type":"handoff"}   (study: asks for a code to open the same
//                      assignment in a window of its own)
//   server -> client   {"type":"welcome","id":..,"scenario":..,"stream":..,"mode":..,"token":..}
//                      {"type":"state",...}   (10 Hz; in a study, while flying): the
//                      same bytes for every worker, serialized once per tick
//                      {"type":"you","id":..,"last_vote":..,"weight":..,"leader":..}
//                      (the worker's own part: before a state, when it changed)
//                      {"type":"phase","phase":"lobby",...}   (study: on every change, and 1/s)
//                      {"type":"vote_ack","action":..}    {"type":"pong","t":..}
//                      (t: the server's clock, unix ms, for the page's clock offset)
//                      {"type":"handoff","code":..,"expires_in_s":..}   (study: single use)
//                      {"type":"error","code":..,"message":..}
#pragma once

#include <array>
#include <nlohmann/json.hpp>
#include <optional>
#include <string>
#include <string_view>
#include <variant>

#include "aggregators/aggregator.hpp"
#include "server/study/lobby.hpp"
#include "sim/geometry.hpp"

namespace crowddrone::server::protocol {

// ---- client -> server ----

struct Vote {
  agg::Action action = agg::Action::forward;
};
/// What a page says of the video it showed since its last ping: the age of
/// its frames (X-Frame-Time against its estimate of the server's clock).
struct VideoSeen {
  double p50_ms = 0, p95_ms = 0;
  double fps = 0;
  int frames = 0;
};
/// Also the heartbeat; in a study it says whether the call's alert can sound
/// (the page's audio is running), if the page says so.
struct Ping {
  std::optional<bool> alert;
  std::optional<VideoSeen> video;
};
struct Ready {};    ///< confirms a call (study)
struct Handoff {};  ///< asks for a hand-off code (study)
using ClientMessage = std::variant<Vote, Ping, Ready, Handoff>;

/// An error reply. The codes a worker can receive:
///   bad_message   not a text frame, or no string field 'type'
///   bad_json      not a JSON object
///   unknown_type  a 'type' other than vote, ping, ready or handoff
///   bad_alert     a ping whose 'alert' is not "on" or "off"
///   bad_video     a ping whose 'video' is not an object of numbers in range
///   bad_vote      a vote whose action is not forward, backward, left or right
///   rate_limited  votes beyond the per-worker limit (told once per flood)
///   too_many_messages  messages of any kind beyond limits.messages_per_s:
///                 dropped unread (told once per flood)
///   bad_messages  limits.bad_messages invalid messages: closed
///   bad_worker_id the URL's workerId is not valid UTF-8, too long, has
///                 control characters or is an anonymous-N name: closed
///   bad_request   (study) another parameter of the URL is not such text: closed
///   too_many_members  (demo) the address made limits.members_per_minute
///                 new members within a minute: closed
///   not_joined    the worker is not in the run (it ended)
///   not_flying    (study) a vote outside the flying phase
///   bad_token     a known assignment (study) or a workerId in use (demo) without its
///                 session token: closed
///   taken_over    the assignment (or the demo's workerId) was opened in another tab: this
///                 one is closed
///   anonymous_refused  (study) a page without an assignment: closed
///   bad_handoff   (study) a hand-off code that is unknown, used, expired or
///                 another assignment's: closed
///   popped_out    (study) the assignment was handed to a window of its own
///                 with a hand-off code: this page is closed
///   no_handoff    (study) a hand-off asked for by a page that has no assignment
struct Error {
  std::string code;
  std::string message;
};

/// Parses one WebSocket message (`is_text`: a text frame). Returns the
/// message, or the error reply to send back.
std::variant<ClientMessage, Error> parse_client(std::string_view payload, bool is_text);

/// A dashboard's first message on /ws/admin: {"type":"auth","token":"..."}.
struct AdminAuthMessage {
  std::string token;
};
/// Parses it. Anything else (a binary frame, not JSON, another type, no
/// string token) is the error reply, code "unauthorized".
std::variant<AdminAuthMessage, Error> parse_admin_auth(std::string_view payload, bool is_text);

/// The error replies the server sends on its own account.
Error rate_limited();
Error too_many_messages();
Error not_joined();
Error not_flying();

// ---- server -> client ----

struct Welcome {
  std::optional<agg::MemberId> id;  ///< null in a study until the worker flies
  std::string scenario;
  std::string stream = "/stream.mjpg";
  std::string mode = "demo";  ///< demo or study
  std::string token;          ///< study: the session token to present on reconnects
};
struct VoteAck {
  agg::Action action = agg::Action::forward;
};
struct Pong {
  double server_unix_ms = 0;
};
/// The answer to a Handoff: the code for the new window's URL fragment.
struct HandoffCode {
  std::string code;
  double expires_in_s = 0;
};

/// What every worker sees at 10 Hz (the shared part of a state message).
struct State {
  double t_s = 0;
  sim::Vec3 position_m;
  double yaw_rad = 0;
  std::optional<agg::Decision> executing;
  int crowd = 0;  ///< connected members, humans and bots
  std::array<int, agg::action_count> tallies{};
  std::optional<agg::MemberId> leader;
  std::string scenario;
  int rings_passed = 0;
  std::optional<int> next_ring;  ///< the id of the ring to fly through next, if the kind has rings
  double distance_m = 0;         ///< to the next ring or the goal
  int walls = 0;                 ///< blocked-path walls that have appeared
  int collisions = 0;
  bool finished = false;
};

/// The personal part: the worker's own last vote, weight and leader flag,
/// sent as its own message only when it changes. The weight is kept to four
/// decimals (as sent), so a drift below that is no change.
struct You {
  agg::MemberId id = 0;
  std::optional<agg::Action> last_vote;
  double weight = 0;
  bool leader = false;
  bool operator==(const You&) const = default;
};
/// Rounds a weight as a You carries it.
double you_weight(double weight);

std::string encode(const Welcome& m);
std::string encode(const VoteAck& m);
std::string encode(const Pong& m);
std::string encode(const HandoffCode& m);
std::string encode(const Error& m);
std::string encode(const study::PhaseView& m);
/// The state message: one serialization per tick, shared by every worker
/// (and /api/state).
std::string encode(const State& m);
std::string encode(const You& m);

}  // namespace crowddrone::server::protocol
