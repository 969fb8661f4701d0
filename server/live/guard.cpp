#include "server/live/guard.hpp"

#include <algorithm>
#include <boost/asio/ip/address.hpp>
#include <nlohmann/json.hpp>

#include "server/base/log.hpp"

namespace crowddrone::server {

namespace {

std::string lower(std::string_view s) {
  std::string out(s);
  std::transform(out.begin(), out.end(), out.begin(),
                 [](unsigned char c) { return static_cast<char>(std::tolower(c)); });
  return out;
}

std::string_view trim(std::string_view s) {
  while (!s.empty() && (s.front() == ' ' || s.front() == '\t')) s.remove_prefix(1);
  while (!s.empty() && (s.back() == ' ' || s.back() == '\t')) s.remove_suffix(1);
  return s;
}

// The address in its one spelling, an IPv4-mapped IPv6 address
// ("::ffff:1.2.3.4", as a listener on "::" sees an IPv4 client) as the IPv4
// address; nullopt when `text` is none.
std::optional<boost::asio::ip::address> parse_address(std::string_view text) {
  boost::system::error_code ec;
  const auto a = boost::asio::ip::make_address(std::string(text), ec);
  if (ec) return std::nullopt;
  if (a.is_v6() && a.to_v6().is_v4_mapped())
    return boost::asio::ip::make_address_v4(boost::asio::ip::v4_mapped, a.to_v6());
  return a;
}

bool trusted(const std::string& address, const std::vector<std::string>& proxies) {
  return std::any_of(proxies.begin(), proxies.end(), [&](const std::string& p) {
    return normal_address(p).value_or(p) == address;
  });
}

// "scheme://host[:port]" without the scheme's default port, lower case.
std::string normal_origin(std::string_view origin) {
  std::string o = lower(trim(origin));
  while (!o.empty() && o.back() == '/') o.pop_back();
  if (o.starts_with("http://") && o.ends_with(":80")) o.resize(o.size() - 3);
  if (o.starts_with("https://") && o.ends_with(":443")) o.resize(o.size() - 4);
  return o;
}

}  // namespace

std::optional<std::string> normal_address(std::string_view text) {
  const auto a = parse_address(text);
  return a ? std::optional<std::string>(a->to_string()) : std::nullopt;
}

std::string client_address(const std::string& peer_address, std::string_view forwarded_for,
                           const std::vector<std::string>& trusted_proxies) {
  std::string peer = normal_address(peer_address).value_or(peer_address);
  if (!trusted(peer, trusted_proxies)) return peer;
  // Right to left: each hop appended the address it saw; the first one no
  // proxy of ours added is the client.
  std::string_view rest = forwarded_for;
  while (!rest.empty()) {
    const std::size_t comma = rest.rfind(',');
    const std::string_view hop =
        trim(comma == std::string_view::npos ? rest : rest.substr(comma + 1));
    rest = comma == std::string_view::npos ? std::string_view{} : rest.substr(0, comma);
    const auto a = normal_address(hop);
    if (!a) return peer;
    if (!trusted(*a, trusted_proxies)) return *a;
  }
  return peer;
}

bool page_over_tls(const std::string& peer, std::string_view forwarded_proto, bool tls,
                   const std::vector<std::string>& trusted_proxies) {
  if (tls) return true;
  if (!trusted(normal_address(peer).value_or(peer), trusted_proxies)) return false;
  // The right-most entry: the one our proxy wrote (as for X-Forwarded-For).
  const std::size_t comma = forwarded_proto.rfind(',');
  return lower(trim(comma == std::string_view::npos ? forwarded_proto
                                                    : forwarded_proto.substr(comma + 1))) ==
         "https";
}

bool origin_allowed(std::string_view origin, std::string_view host, bool tls,
                    const std::vector<std::string>& allowed) {
  if (origin.empty()) return true;
  const std::string o = normal_origin(origin);
  if (allowed.empty()) {
    if (host.empty()) return false;
    return o == normal_origin(std::string(tls ? "https://" : "http://") + std::string(host));
  }
  return std::any_of(allowed.begin(), allowed.end(),
                     [&](const std::string& a) { return a == "*" || normal_origin(a) == o; });
}

std::string check_url_text(std::string_view value, std::size_t max_bytes, std::string_view what) {
  const std::string name(what);
  if (value.size() > max_bytes)
    return name + " has at most " + std::to_string(max_bytes) + " bytes";
  for (const char c : value)
    if (static_cast<unsigned char>(c) < 0x20 || c == 0x7f)
      return name + " has no control characters";
  try {
    (void)nlohmann::json(std::string(value)).dump();  // throws on invalid UTF-8
  } catch (const nlohmann::json::type_error&) {
    return name + " must be valid UTF-8";
  }
  return {};
}

std::string check_worker_id(std::string_view id) {
  if (std::string why = check_url_text(id, 64, "a worker id"); !why.empty()) return why;
  if (id.starts_with("anonymous-")) return "anonymous-N names belong to visitors without an id";
  return {};
}

bool TokenBucket::take(Clock::time_point now) {
  const double dt = std::chrono::duration<double>(now - last_).count();
  last_ = now;
  tokens_ = std::min(burst_, tokens_ + std::max(0.0, dt) * rate_);
  if (tokens_ < 1.0) return false;
  tokens_ -= 1.0;
  return true;
}

namespace {

// Each kind of connection: its name and its two caps, in ConnectionKind's order.
struct KindRow {
  ConnectionKind kind;
  const char* name;
  int AddressBook::Caps::*cap;
  int AddressBook::Caps::*per_address;
};
using Caps = AddressBook::Caps;
constexpr KindRow kind_rows[] = {
    {ConnectionKind::http, "http", &Caps::max_http, &Caps::http_per_address},
    {ConnectionKind::worker, "worker", &Caps::max_workers, &Caps::workers_per_address},
    {ConnectionKind::viewer, "viewer", &Caps::max_viewers, &Caps::viewers_per_address},
    {ConnectionKind::admin, "admin", &Caps::max_admins, &Caps::admins_per_address},
};
static_assert(std::size(kind_rows) == connection_kinds);
constexpr bool rows_in_order() {
  for (std::size_t i = 0; i < std::size(kind_rows); ++i)
    if (static_cast<std::size_t>(kind_rows[i].kind) != i) return false;
  return true;
}
static_assert(rows_in_order());

constexpr const KindRow& row_of(ConnectionKind kind) {
  return kind_rows[static_cast<std::size_t>(kind)];
}

}  // namespace

const char* to_string(ConnectionKind kind) { return row_of(kind).name; }

AddressBook::Slot& AddressBook::Slot::operator=(Slot&& other) noexcept {
  if (this != &other) {
    release();
    book_ = std::exchange(other.book_, nullptr);
    kind_ = other.kind_;
    address_ = std::move(other.address_);
  }
  return *this;
}

void AddressBook::Slot::release() {
  if (book_ != nullptr) std::exchange(book_, nullptr)->give_back(kind_, address_);
}

int AddressBook::cap(ConnectionKind kind) const { return caps_.*row_of(kind).cap; }

int AddressBook::per_address(ConnectionKind kind) const { return caps_.*row_of(kind).per_address; }

std::string address_group(const std::string& address) {
  const auto a = parse_address(address);
  if (!a) return address;
  if (a->is_v4()) return a->to_string();
  // One IPv6 subscriber holds a /64 (RFC 6177): its addresses are one client.
  auto bytes = a->to_v6().to_bytes();
  std::fill(bytes.begin() + 8, bytes.end(), 0);
  return boost::asio::ip::address_v6(bytes).to_string() + "/64";
}

AddressBook::Taken AddressBook::take(ConnectionKind kind, const std::string& client, bool exempt) {
  const auto k = static_cast<int>(kind);
  const std::string address = address_group(client);
  std::lock_guard lock(mutex_);
  if (open_[k] >= cap(kind)) {
    if (refused_[k]++ % 1000 == 0)
      log().warn("limits: refused a {} connection from {}: {} open is the budget ({} refused)",
                 to_string(kind), address, open_[k], refused_[k]);
    return {{}, Refusal::budget};
  }
  const int per = per_address(kind);
  auto it = entries_.find(address);
  if (!exempt && per > 0 && it != entries_.end() && it->second.open[k] >= per) {
    if (refused_[k]++ % 1000 == 0)
      log().warn("limits: refused a {} connection from {}: {} open from that address ({} refused)",
                 to_string(kind), address, per, refused_[k]);
    return {{}, Refusal::address};
  }
  if (it == entries_.end()) {
    if (entries_.size() >= caps_.max_addresses) prune(std::chrono::steady_clock::now());
    it = entries_.try_emplace(address).first;
  }
  ++it->second.open[k];
  ++open_[k];
  return {Slot(this, kind, address), Refusal::none};
}

void AddressBook::give_back(ConnectionKind kind, const std::string& address) {
  const auto k = static_cast<int>(kind);
  std::lock_guard lock(mutex_);
  --open_[k];
  auto it = entries_.find(address);
  if (it == entries_.end()) return;
  --it->second.open[k];
  const Entry& e = it->second;
  if (e.members.empty() &&
      std::all_of(std::begin(e.open), std::end(e.open), [](int n) { return n == 0; }))
    entries_.erase(it);
}

bool AddressBook::new_member(const std::string& client, std::chrono::steady_clock::time_point now) {
  if (caps_.members_per_minute <= 0) return true;
  const std::string address = address_group(client);
  std::lock_guard lock(mutex_);
  if (entries_.size() >= caps_.max_addresses && !entries_.contains(address)) {
    prune(now);
    // Still full: as many addresses as that are not one client's members.
    if (entries_.size() >= caps_.max_addresses) return true;
  }
  Entry& e = entries_[address];
  std::erase_if(e.members, [now](auto t) { return now - t >= std::chrono::seconds(60); });
  if (static_cast<int>(e.members.size()) >= caps_.members_per_minute) {
    if (members_refused_++ % 100 == 0)
      log().warn("limits: refused a new member from {}: {} within a minute ({} refused)", address,
                 caps_.members_per_minute, members_refused_);
    return false;
  }
  e.members.push_back(now);
  return true;
}

void AddressBook::prune(std::chrono::steady_clock::time_point now) {
  for (auto it = entries_.begin(); it != entries_.end();) {
    Entry& e = it->second;
    std::erase_if(e.members, [now](auto t) { return now - t >= std::chrono::seconds(60); });
    const bool idle = e.members.empty() && std::all_of(std::begin(e.open), std::end(e.open),
                                                       [](int n) { return n == 0; });
    it = idle ? entries_.erase(it) : std::next(it);
  }
}

int AddressBook::open(ConnectionKind kind) const {
  std::lock_guard lock(mutex_);
  return open_[static_cast<int>(kind)];
}

int AddressBook::open(ConnectionKind kind, const std::string& client) const {
  std::lock_guard lock(mutex_);
  const auto it = entries_.find(address_group(client));
  return it == entries_.end() ? 0 : it->second.open[static_cast<int>(kind)];
}

std::uint64_t AddressBook::refused(ConnectionKind kind) const {
  std::lock_guard lock(mutex_);
  return refused_[static_cast<int>(kind)];
}

std::uint64_t AddressBook::members_refused() const {
  std::lock_guard lock(mutex_);
  return members_refused_;
}

}  // namespace crowddrone::server
