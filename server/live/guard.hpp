// What the front end checks before it spends anything on a client, without
// sockets so that tests call it directly:
//   - who the client is: its address, or behind a trusted proxy the address
//     the proxy forwarded (client_address);
//   - whether a WebSocket's page may open it (origin_allowed);
//   - whether a worker id may be flown as (check_worker_id);
//   - the connection budgets, per kind in all and per address, and the rate
//     of new members per address (AddressBook);
//   - a token bucket, for messages per connection (TokenBucket).
//
// Workload: the book is asked once per connection and once per member, under
// one mutex; its table holds an entry per address with something open or a
// member made within the last minute, and at most max_addresses of the latter.
#pragma once

#include <chrono>
#include <cstddef>
#include <cstdint>
#include <memory>
#include <mutex>
#include <optional>
#include <string>
#include <string_view>
#include <unordered_map>
#include <vector>

namespace crowddrone::server {

/// The client's address: `peer` itself, or, when `peer` is one of
/// `trusted_proxies`, the right-most address of `forwarded_for` (the
/// X-Forwarded-For header) that is not itself a trusted proxy. An unparsable
/// forwarded address is ignored (the peer's is used). An IPv4-mapped IPv6
/// address ("::ffff:1.2.3.4") is given as the IPv4 one.
std::string client_address(const std::string& peer, std::string_view forwarded_for,
                           const std::vector<std::string>& trusted_proxies);

/// An address in its one spelling, an IPv4-mapped IPv6 address
/// ("::ffff:1.2.3.4", as a listener on "::" sees an IPv4 client) as the IPv4
/// one; nullopt when `text` is not an address.
std::optional<std::string> normal_address(std::string_view text);

/// What the caps per address count as one client: an IPv4 address, or an
/// IPv6 address's /64 ("2001:db8:1:2::/64"); anything else as it is.
std::string address_group(const std::string& address);

/// Whether the client's page came over HTTPS: `tls` (this connection is
/// TLS), or, when `peer` is one of `trusted_proxies`, the last scheme of its
/// X-Forwarded-Proto (`forwarded_proto`, the one that proxy wrote) is https.
/// What anyone else sends there is ignored.
bool page_over_tls(const std::string& peer, std::string_view forwarded_proto, bool tls,
                   const std::vector<std::string>& trusted_proxies);

/// Whether a WebSocket upgrade whose page sent `origin` may proceed. No
/// Origin (not a browser: a browser always sends one) may. With `allowed`
/// empty the page must come from the request's own `host` (scheme http, or
/// https when `tls`); otherwise `origin` must be one of `allowed`
/// ("https://study.example.org"; "*" allows any). Scheme and host compare
/// without case.
bool origin_allowed(std::string_view origin, std::string_view host, bool tls,
                    const std::vector<std::string>& allowed);

/// Why a value from a page's URL (`what`: its name, for the message) cannot
/// be used, or "" when it can: valid UTF-8 without control characters, at
/// most `max_bytes`.
std::string check_url_text(std::string_view value, std::size_t max_bytes, std::string_view what);

/// Why a worker id given in a page's URL cannot be flown as, or "" when it
/// can: check_url_text with 64 bytes, and not of the form anonymous-N (the
/// names of visitors without one).
std::string check_worker_id(std::string_view id);

/// A token bucket: `rate` per second sustained, `burst` at once.
class TokenBucket {
 public:
  using Clock = std::chrono::steady_clock;
  TokenBucket(double rate, double burst, Clock::time_point now = Clock::now())
      : rate_(rate), burst_(burst), tokens_(burst), last_(now) {}
  /// Takes one token if there is one.
  bool take(Clock::time_point now = Clock::now());

 private:
  double rate_, burst_, tokens_;
  Clock::time_point last_;
};

enum class ConnectionKind : std::uint8_t { http, worker, viewer, admin };
inline constexpr std::size_t connection_kinds = 4;
const char* to_string(ConnectionKind kind);

class AddressBook {
 public:
  struct Caps {
    int max_http = 1024;  ///< HTTP connections not (yet) upgraded, in all
    int max_workers = 3000;
    int max_viewers = 1000;
    int max_admins = 16;
    int http_per_address = 64;  ///< 0: no cap per address
    int workers_per_address = 8;
    int viewers_per_address = 8;
    int admins_per_address = 4;
    int members_per_minute = 20;  ///< new members per address per minute
    std::size_t max_addresses = 100000;
  };
  explicit AddressBook(Caps caps) : caps_(caps) {}

  /// A connection's place in its budget, given back when destroyed.
  class Slot {
   public:
    Slot() = default;
    Slot(Slot&& other) noexcept { *this = std::move(other); }
    Slot& operator=(Slot&& other) noexcept;
    Slot(const Slot&) = delete;
    Slot& operator=(const Slot&) = delete;
    ~Slot() { release(); }
    void release();
    explicit operator bool() const { return book_ != nullptr; }

   private:
    friend class AddressBook;
    Slot(AddressBook* book, ConnectionKind kind, std::string address)
        : book_(book), kind_(kind), address_(std::move(address)) {}
    AddressBook* book_ = nullptr;
    ConnectionKind kind_ = ConnectionKind::http;
    std::string address_;
  };

  /// Why a refusal happened (for the log and the client's message).
  enum class Refusal : std::uint8_t { none, budget, address };
  struct Taken {
    Slot slot;  ///< empty when refused
    Refusal refusal = Refusal::none;
  };
  /// A place for one connection of `kind` from `address` (counted by its
  /// address_group, as new_member and open); `exempt` (a trusted proxy)
  /// skips the per-address cap.
  Taken take(ConnectionKind kind, const std::string& address, bool exempt = false);

  /// A new member from `address` at `now`: false when the address made
  /// members_per_minute of them within the last 60 s.
  bool new_member(const std::string& address,
                  std::chrono::steady_clock::time_point now = std::chrono::steady_clock::now());

  int open(ConnectionKind kind) const;                              ///< in all, now
  int open(ConnectionKind kind, const std::string& address) const;  ///< from one address
  std::uint64_t refused(ConnectionKind kind) const;                 ///< since start
  std::uint64_t members_refused() const;
  const Caps& caps() const { return caps_; }

 private:
  static constexpr int kinds = static_cast<int>(connection_kinds);
  struct Entry {
    int open[kinds] = {};
    std::vector<std::chrono::steady_clock::time_point> members;  // within the last minute
  };
  void give_back(ConnectionKind kind, const std::string& address);
  int cap(ConnectionKind kind) const;
  int per_address(ConnectionKind kind) const;
  void prune(std::chrono::steady_clock::time_point now);  // under mutex_

  const Caps caps_;
  mutable std::mutex mutex_;
  std::unordered_map<std::string, Entry> entries_;
  int open_[kinds] = {};
  std::uint64_t refused_[kinds] = {};
  std::uint64_t members_refused_ = 0;
};

}  // namespace crowddrone::server
