#include "server/mturk/sigv4.hpp"

#include <openssl/crypto.h>
#include <openssl/evp.h>
#include <openssl/hmac.h>

#include <algorithm>
#include <array>
#include <cstdio>
#include <map>
#include <stdexcept>
#include <utility>

namespace crowddrone::server::mturk {

namespace {

constexpr std::string_view algorithm = "AWS4-HMAC-SHA256";
constexpr std::string_view terminator = "aws4_request";

using Digest = std::array<unsigned char, 32>;  // SHA-256 and HMAC-SHA256 outputs

// Key material that wipes itself: the derived keys are as good as the secret
// for a day, so they must not linger in freed memory.
struct Key {
  Digest bytes{};
  Key() = default;
  Key(const Key&) = delete;
  Key& operator=(const Key&) = delete;
  ~Key() { OPENSSL_cleanse(bytes.data(), bytes.size()); }
};

// Wipes a string holding the secret when it goes out of scope.
struct Wipe {
  std::string& text;
  explicit Wipe(std::string& t) : text(t) {}
  Wipe(const Wipe&) = delete;
  Wipe& operator=(const Wipe&) = delete;
  ~Wipe() { OPENSSL_cleanse(text.data(), text.size()); }
};

std::string hex(const unsigned char* p, std::size_t n) {
  static constexpr char digits[] = "0123456789abcdef";
  std::string s(2 * n, '0');
  for (std::size_t i = 0; i < n; ++i) {
    s[2 * i] = digits[p[i] >> 4];
    s[2 * i + 1] = digits[p[i] & 15];
  }
  return s;
}

std::string sha256_hex(std::string_view data) {
  Digest out{};
  unsigned int len = 0;
  if (EVP_Digest(data.data(), data.size(), out.data(), &len, EVP_sha256(), nullptr) != 1 ||
      len != out.size())
    throw std::runtime_error("SigV4: SHA-256 failed");
  return hex(out.data(), out.size());
}

void hmac(const unsigned char* key, std::size_t key_size, std::string_view data, Digest& out) {
  unsigned int len = 0;
  if (HMAC(EVP_sha256(), key, static_cast<int>(key_size),
           reinterpret_cast<const unsigned char*>(data.data()), data.size(), out.data(),
           &len) == nullptr ||
      len != out.size())
    throw std::runtime_error("SigV4: HMAC-SHA256 failed");
}

bool is_unreserved(unsigned char c) {
  return (c >= 'A' && c <= 'Z') || (c >= 'a' && c <= 'z') || (c >= '0' && c <= '9') || c == '-' ||
         c == '.' || c == '_' || c == '~';
}

// RFC 3986 percent-encoding: unreserved characters (and '/' when asked) as
// they are, every other byte as %XX with uppercase hex digits.
std::string uri_encode(std::string_view s, bool keep_slash) {
  static constexpr char digits[] = "0123456789ABCDEF";
  std::string out;
  out.reserve(s.size());
  for (const char ch : s) {
    const auto c = static_cast<unsigned char>(ch);
    if (is_unreserved(c) || (keep_slash && c == '/')) {
      out += ch;
    } else {
      out += '%';
      out += digits[c >> 4];
      out += digits[c & 15];
    }
  }
  return out;
}

int hex_value(char c) {
  if (c >= '0' && c <= '9') return c - '0';
  if (c >= 'a' && c <= 'f') return c - 'a' + 10;
  if (c >= 'A' && c <= 'F') return c - 'A' + 10;
  return -1;
}

// %XX sequences decoded; a '%' not followed by two hex digits stays literal.
std::string uri_decode(std::string_view s) {
  std::string out;
  out.reserve(s.size());
  for (std::size_t i = 0; i < s.size(); ++i) {
    if (s[i] == '%' && i + 2 < s.size() && hex_value(s[i + 1]) >= 0 && hex_value(s[i + 2]) >= 0) {
      out += static_cast<char>(hex_value(s[i + 1]) * 16 + hex_value(s[i + 2]));
      i += 2;
    } else {
      out += s[i];
    }
  }
  return out;
}

// The generic (non-S3) path rule, as AWS's JavaScript SDK applies it: empty
// and "." segments dropped, ".." removes the one before, a trailing '/' kept.
std::string canonical_path(std::string_view path) {
  if (path.empty()) return "/";
  if (path.front() != '/') throw std::invalid_argument("SigV4: the path must start with '/'");
  std::vector<std::string_view> segments;
  std::size_t start = 1;
  while (start <= path.size()) {
    std::size_t end = path.find('/', start);
    if (end == std::string_view::npos) end = path.size();
    const std::string_view segment = path.substr(start, end - start);
    if (segment == "..") {
      if (!segments.empty()) segments.pop_back();
    } else if (!segment.empty() && segment != ".") {
      segments.push_back(segment);
    }
    start = end + 1;
  }
  std::string normalised = "/";
  for (std::size_t i = 0; i < segments.size(); ++i) {
    if (i > 0) normalised += '/';
    normalised += segments[i];
  }
  if (!segments.empty() && path.back() == '/') normalised += '/';
  return uri_encode(normalised, true);
}

std::string canonical_query(std::string_view query) {
  std::vector<std::pair<std::string, std::string>> params;
  std::size_t start = 0;
  while (start <= query.size()) {
    std::size_t end = query.find('&', start);
    if (end == std::string_view::npos) end = query.size();
    const std::string_view param = query.substr(start, end - start);
    if (!param.empty()) {
      const std::size_t eq = param.find('=');
      const std::string_view name = param.substr(0, eq);
      const std::string_view value =
          eq == std::string_view::npos ? std::string_view() : param.substr(eq + 1);
      params.emplace_back(uri_encode(uri_decode(name), false),
                          uri_encode(uri_decode(value), false));
    }
    start = end + 1;
  }
  // By name, then by value: sorting "name=value" strings whole would put
  // "a-b=1" before "a=2".
  std::sort(params.begin(), params.end());
  std::string out;
  for (const auto& [name, value] : params) {
    if (!out.empty()) out += '&';
    out += name;
    out += '=';
    out += value;
  }
  return out;
}

bool is_token_char(unsigned char c) {
  return (c >= 'A' && c <= 'Z') || (c >= 'a' && c <= 'z') || (c >= '0' && c <= '9') ||
         std::string_view("!#$%&'*+-.^_`|~").find(static_cast<char>(c)) != std::string_view::npos;
}

std::string lowercase_name(std::string_view name) {
  if (name.empty()) throw std::invalid_argument("SigV4: a header has an empty name");
  std::string out(name);
  for (char& ch : out) {
    const auto c = static_cast<unsigned char>(ch);
    // The name is not echoed: it could be a value pasted in by mistake.
    if (!is_token_char(c)) throw std::invalid_argument("SigV4: a header name is not an HTTP token");
    if (c >= 'A' && c <= 'Z') ch = static_cast<char>(c - 'A' + 'a');
  }
  return out;
}

bool is_blank(char c) { return c == ' ' || c == '\t'; }

// Trimmed, runs of blanks collapsed; the lines of a folded value joined by ','.
std::string canonical_value(std::string_view value) {
  std::string out;
  std::size_t start = 0;
  while (start <= value.size()) {
    std::size_t end = value.find_first_of("\r\n", start);
    if (end == std::string_view::npos) end = value.size();
    std::string line;
    bool pending_blank = false;
    for (const char c : value.substr(start, end - start)) {
      if (is_blank(c)) {
        pending_blank = !line.empty();
        continue;
      }
      if (pending_blank) line += ' ';
      pending_blank = false;
      line += c;
    }
    if (!line.empty()) {
      if (!out.empty()) out += ',';
      out += line;
    }
    start = end + 1;
  }
  return out;
}

struct Canonical {
  std::string request;
  std::string signed_headers;
};

Canonical canonicalise(const Request& request) {
  if (request.method.empty()) throw std::invalid_argument("SigV4: the request has no method");
  std::map<std::string, std::string> headers;  // lowercase name -> values joined by ','
  for (const Header& h : request.headers) {
    std::string name = lowercase_name(h.name);
    if (name == "authorization") continue;  // so that signing again is signing the same thing
    auto [it, fresh] = headers.try_emplace(std::move(name), canonical_value(h.value));
    if (!fresh) {
      it->second += ',';
      it->second += canonical_value(h.value);
    }
  }
  if (!headers.contains("host"))
    throw std::invalid_argument("SigV4: the request has no Host header");

  Canonical c;
  c.request = request.method + '\n' + canonical_path(request.path) + '\n' +
              canonical_query(request.query) + '\n';
  for (const auto& [name, value] : headers) {
    c.request += name;
    c.request += ':';
    c.request += value;
    c.request += '\n';
    if (!c.signed_headers.empty()) c.signed_headers += ';';
    c.signed_headers += name;
  }
  c.request += '\n' + c.signed_headers + '\n' + sha256_hex(request.body);
  return c;
}

// "YYYYMMDDTHHMMSSZ", checked by shape: the date is the first eight characters.
std::string_view date_of(std::string_view amz_time) {
  bool ok = amz_time.size() == 16 && amz_time[8] == 'T' && amz_time[15] == 'Z';
  for (std::size_t i = 0; ok && i < 15; ++i)
    if (i != 8) ok = amz_time[i] >= '0' && amz_time[i] <= '9';
  if (!ok) throw std::invalid_argument("SigV4: the time must be YYYYMMDDTHHMMSSZ");
  return amz_time.substr(0, 8);
}

void check_scope(const Scope& scope) {
  if (scope.region.empty() || scope.service.empty())
    throw std::invalid_argument("SigV4: the scope needs a region and a service");
}

std::string credential_scope(const Scope& scope, std::string_view amz_time) {
  check_scope(scope);
  std::string s(date_of(amz_time));
  s += '/' + scope.region + '/' + scope.service + '/';
  s += terminator;
  return s;
}

// Replaces the first header called `name` (any case), drops its repeats, or
// appends one.
void set_header(std::vector<Header>& headers, std::string_view name, std::string value) {
  const std::string lower = lowercase_name(name);
  auto found = headers.end();
  for (auto it = headers.begin(); it != headers.end();) {
    if (lowercase_name(it->name) != lower) {
      ++it;
    } else if (found == headers.end()) {
      found = it++;
    } else {
      const auto offset = found - headers.begin();
      it = headers.erase(it);
      found = headers.begin() + offset;
    }
  }
  if (found != headers.end())
    found->value = std::move(value);
  else
    headers.push_back({std::string(name), std::move(value)});
}

}  // namespace

std::string canonical_request(const Request& request) { return canonicalise(request).request; }

std::string string_to_sign(std::string_view canonical_request, const Scope& scope,
                           std::string_view amz_time) {
  std::string s(algorithm);
  s += '\n';
  s += amz_time;
  s += '\n';
  s += credential_scope(scope, amz_time);
  s += '\n';
  s += sha256_hex(canonical_request);
  return s;
}

std::string signature(const Credentials& credentials, const Scope& scope, std::string_view amz_time,
                      std::string_view string_to_sign) {
  const std::string_view date = date_of(amz_time);
  check_scope(scope);
  if (credentials.secret_access_key.empty())
    throw std::invalid_argument("SigV4: the secret access key is empty");

  // kSigning = HMAC(HMAC(HMAC(HMAC("AWS4" + secret, date), region), service), "aws4_request")
  Key date_key, region_key, service_key, signing_key;
  {
    std::string first = "AWS4" + credentials.secret_access_key;
    const Wipe wipe_first{first};
    hmac(reinterpret_cast<const unsigned char*>(first.data()), first.size(), date, date_key.bytes);
  }
  hmac(date_key.bytes.data(), date_key.bytes.size(), scope.region, region_key.bytes);
  hmac(region_key.bytes.data(), region_key.bytes.size(), scope.service, service_key.bytes);
  hmac(service_key.bytes.data(), service_key.bytes.size(), terminator, signing_key.bytes);

  Digest out{};
  hmac(signing_key.bytes.data(), signing_key.bytes.size(), string_to_sign, out);
  return hex(out.data(), out.size());
}

std::string authorization_header(const Request& request, const Credentials& credentials,
                                 const Scope& scope, std::string_view amz_time) {
  if (credentials.access_key_id.empty())
    throw std::invalid_argument("SigV4: the access key id is empty");
  const Canonical canonical = canonicalise(request);
  const std::string scope_text = credential_scope(scope, amz_time);
  const std::string to_sign = string_to_sign(canonical.request, scope, amz_time);
  std::string header(algorithm);
  header += " Credential=" + credentials.access_key_id + '/' + scope_text;
  header += ", SignedHeaders=" + canonical.signed_headers;
  header += ", Signature=" + signature(credentials, scope, amz_time, to_sign);
  return header;
}

void sign(Request& request, const Credentials& credentials, const Scope& scope,
          std::string_view amz_time) {
  date_of(amz_time);  // before anything is changed
  Request signed_request = request;
  set_header(signed_request.headers, "X-Amz-Date", std::string(amz_time));
  if (!credentials.session_token.empty())
    set_header(signed_request.headers, "X-Amz-Security-Token", credentials.session_token);
  std::string authorization = authorization_header(signed_request, credentials, scope, amz_time);
  set_header(signed_request.headers, "Authorization", std::move(authorization));
  request = std::move(signed_request);
}

std::string amz_time(std::chrono::system_clock::time_point t) {
  using namespace std::chrono;
  const auto s = floor<seconds>(t);
  const auto d = floor<days>(s);
  const year_month_day ymd{d};
  const hh_mm_ss hms{s - d};
  std::array<char, 32> buf{};
  std::snprintf(buf.data(), buf.size(), "%04d%02u%02uT%02d%02d%02dZ", static_cast<int>(ymd.year()),
                static_cast<unsigned>(ymd.month()), static_cast<unsigned>(ymd.day()),
                static_cast<int>(hms.hours().count()), static_cast<int>(hms.minutes().count()),
                static_cast<int>(hms.seconds().count()));
  return std::string(buf.data(), 16);
}

}  // namespace crowddrone::server::mturk
