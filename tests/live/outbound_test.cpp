// A worker's outbound side: replies are never evicted by state, and only the
// newest "you" and the newest state are ever sent.
#include <catch2/catch.hpp>

#include "server/live/outbound.hpp"

using crowddrone::server::Outbound;

namespace {
std::string text_of(const Outbound::Message& m) {
  return std::holds_alternative<std::string>(m) ? std::get<std::string>(m)
                                                : *std::get<std::shared_ptr<const std::string>>(m);
}
}  // namespace

TEST_CASE("replies come first and in order, then only the newest state", "[live][ws]") {
  Outbound out(16);
  CHECK(out.empty());
  CHECK_FALSE(out.next().has_value());
  out.state(std::make_shared<const std::string>("state 0"));
  for (int i = 0; i < 5; ++i) CHECK(out.reply("ack " + std::to_string(i)));
  for (int i = 1; i <= 150; ++i)  // a slow worker: many states arrive before it drains
    out.state(std::make_shared<const std::string>("state " + std::to_string(i)));
  std::vector<std::string> sent;
  while (auto m = out.next()) sent.push_back(text_of(*m));
  CHECK(sent == std::vector<std::string>{"ack 0", "ack 1", "ack 2", "ack 3", "ack 4", "state 150"});
  CHECK(out.empty());
}

TEST_CASE("replies are bounded: past the limit the newest is refused", "[live][ws]") {
  Outbound out(3);
  CHECK(out.reply("a"));
  CHECK(out.reply("b"));
  CHECK(out.reply("c"));
  CHECK_FALSE(out.reply("d"));
  out.state(std::make_shared<const std::string>("s"));
  std::vector<std::string> sent;
  while (auto m = out.next()) sent.push_back(text_of(*m));
  CHECK(sent == std::vector<std::string>{"a", "b", "c", "s"});
  CHECK(out.reply("e"));  // room again
}

TEST_CASE("the newest 'you' goes out after the replies and before the state", "[live][ws]") {
  Outbound out(16);
  out.state(std::make_shared<const std::string>("state 1"));
  out.you("you 1");
  CHECK(out.reply("ack"));
  out.you("you 2");  // changed again before the writer woke: only the newest
  out.state(std::make_shared<const std::string>("state 2"));
  CHECK_FALSE(out.empty());
  std::vector<std::string> sent;
  while (auto m = out.next()) sent.push_back(text_of(*m));
  CHECK(sent == std::vector<std::string>{"ack", "you 2", "state 2"});
  CHECK(out.empty());
  out.you("you 3");  // alone
  CHECK_FALSE(out.empty());
  REQUIRE(out.next().has_value());
  CHECK(out.empty());
}
