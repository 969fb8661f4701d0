// What a worker session has to send, in the order it is sent: replies
// (welcome, vote_ack, pong, errors) first and in order, then the newest
// "you" (the worker's own part, when it changed), then the newest state.
// Replies are bounded (a worker that sends but never reads cannot grow
// memory: past the limit the newest reply is refused); "you" and the state
// are latest-wins slots, so a state never evicts a reply, and a slow worker
// is only ever sent the newest of each. No locking: the session's strand
// owns it.
#pragma once

#include <cstddef>
#include <deque>
#include <memory>
#include <optional>
#include <string>
#include <variant>

namespace crowddrone::server {

class Outbound {
 public:
  using Message = std::variant<std::string, std::shared_ptr<const std::string>>;

  explicit Outbound(std::size_t max_replies = 16) : max_replies_(max_replies) {}

  /// Queues a reply; false (nothing queued) when max_replies are waiting.
  bool reply(std::string text) {
    if (replies_.size() >= max_replies_) return false;
    replies_.push_back(std::move(text));
    return true;
  }
  /// Replaces the state not yet sent, if any.
  void state(std::shared_ptr<const std::string> text) { state_ = std::move(text); }
  /// Replaces the "you" not yet sent, if any.
  void you(std::string text) { you_ = std::move(text); }

  bool empty() const { return replies_.empty() && !you_ && !state_; }
  /// The next message to write: the oldest reply, else "you", else the
  /// state; nullopt when empty.
  std::optional<Message> next() {
    if (!replies_.empty()) {
      Message m = std::move(replies_.front());
      replies_.pop_front();
      return m;
    }
    if (you_) {
      Message m = std::move(*you_);
      you_.reset();
      return m;
    }
    if (state_) return Message(std::move(state_));
    return std::nullopt;
  }

 private:
  std::size_t max_replies_;
  std::deque<std::string> replies_;
  std::optional<std::string> you_;
  std::shared_ptr<const std::string> state_;
};

}  // namespace crowddrone::server
