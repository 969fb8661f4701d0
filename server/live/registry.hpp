// Who is connected: every open worker session and every authorized dashboard,
// in the shape of Beast's chat example (its `shared_state`): the list behind a
// private mutex, a session joins once it is accepted and leaves in its
// destructor, and the others visit a copy taken under the lock, so that no
// callback runs while it is held. The workers' registry also keeps the demo's
// bans and its claims on names.
// Internal to server/live/: the sessions, the broadcast and the listener.
#pragma once

#include <cstdint>
#include <map>
#include <memory>
#include <mutex>
#include <optional>
#include <set>
#include <string>
#include <utility>
#include <vector>

namespace crowddrone::server {

class WorkerHandle;  // session.hpp

/// The open sessions of one kind (`Handle`: WorkerHandle or AdminHandle).
template <class Handle>
class Registry {
 public:
  /// Called once a session is accepted (it must be owned by a shared_ptr).
  void join(const std::shared_ptr<Handle>& session) {
    std::lock_guard lock(mutex_);
    sessions_.emplace_back(session.get(), session);
  }
  /// Called by the session's destructor (so none is left behind, whatever ended it).
  void leave(const Handle* session) {
    std::lock_guard lock(mutex_);
    std::erase_if(sessions_, [session](const Entry& e) { return e.first == session; });
  }
  /// The open sessions, into `out` (cleared first; kept by the caller to reuse
  /// its storage). The copies are taken under the lock and used outside it.
  void snapshot(std::vector<std::shared_ptr<Handle>>& out) const {
    out.clear();
    std::lock_guard lock(mutex_);
    out.reserve(sessions_.size());
    for (const Entry& e : sessions_)
      if (auto s = e.second.lock()) out.push_back(std::move(s));
  }
  /// Calls `f` with every open session, outside the lock.
  template <class F>
  void for_each(F&& f) const {
    std::vector<std::shared_ptr<Handle>> open;
    snapshot(open);
    for (const auto& s : open) f(*s);
  }
  /// How many sessions are open.
  std::size_t size() const {
    std::lock_guard lock(mutex_);
    return sessions_.size();
  }

 private:
  // The pointer identifies the session in leave(), when its weak_ptr has expired.
  using Entry = std::pair<const Handle*, std::weak_ptr<Handle>>;
  mutable std::mutex mutex_;
  std::vector<Entry> sessions_;
};

/// The demo's hold on a workerId, made by its first visit, which was given a
/// session token: while the holder is connected, or until the token's expiry,
/// the name is taken back only with that token.
struct NameClaim {
  std::weak_ptr<WorkerHandle> holder;  ///< the session flying under the name (expired: none)
  std::int64_t expires_unix_s = 0;     ///< the token's expiry (Unix seconds)
};

/// Every open worker session, and the demo's bans and claims on names (a
/// study bans, and issues tokens, in its lobby).
class WorkerRegistry : public Registry<WorkerHandle> {
 public:
  /// What a visit made of its name: the token for its welcome and the
  /// session that had the name until now (null: none).
  struct Claim {
    std::string token;
    std::shared_ptr<WorkerHandle> taken_from;
  };

  void ban(const std::string& name) {
    std::lock_guard lock(names_mutex_);
    banned_.insert(name);
  }
  bool banned(const std::string& name) const {
    std::lock_guard lock(names_mutex_);
    return banned_.contains(name);
  }

  /// A name in use (its holder connected, or its token not yet expired) is
  /// taken back only with the token its claim was given (`token_for(expiry)`
  /// makes it, so an older claim's token is no use; `equal` compares in
  /// constant time), and `self` becomes its holder. Any other name is claimed
  /// anew, with a token that expires at now + ttl_s. A claim with neither a
  /// holder nor life left is dropped here. Null: refused, the claim untouched.
  template <class TokenFor, class Equal>
  std::optional<Claim> claim(const std::string& name, const std::string& presented,
                             const std::shared_ptr<WorkerHandle>& self, std::int64_t now,
                             std::int64_t ttl_s, TokenFor&& token_for, Equal&& equal) {
    const auto lapsed = [now](const NameClaim& c) {
      return c.holder.expired() && now >= c.expires_unix_s;
    };
    std::lock_guard lock(names_mutex_);
    if (auto it = claims_.find(name); it != claims_.end() && !lapsed(it->second)) {
      NameClaim& held = it->second;
      if (!equal(presented, token_for(held.expires_unix_s))) return std::nullopt;
      Claim taken{presented, held.holder.lock()};
      held.holder = self;
      return taken;
    }
    std::erase_if(claims_, [&lapsed](const auto& entry) { return lapsed(entry.second); });
    const std::int64_t expires = now + ttl_s;
    claims_[name] = NameClaim{self, expires};
    return Claim{token_for(expires), nullptr};
  }

 private:
  mutable std::mutex names_mutex_;  // banned_ and claims_
  std::set<std::string> banned_;
  std::map<std::string, NameClaim> claims_;
};

}  // namespace crowddrone::server
