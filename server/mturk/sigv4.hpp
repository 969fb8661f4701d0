// AWS Signature Version 4 for requests in the Authorization header, the way
// the MTurk requester client signs every call (service "mturk-requester",
// region "us-east-1"). Pure functions of (request, credentials, scope, time):
// no clock, no I/O, so a test signs with the suite's fixed time and a test
// double of the service recomputes the same signature from what it received.
//
// The steps are exposed one by one because AWS's test suite checks each
// (canonical request, string to sign, Authorization header); sign() chains
// them. Workload: one signature per API call, a few per second at most.
//
// Secrets (the secret access key, the session token, the derived signing key)
// never appear in an exception's text; intermediate key material is wiped.
#pragma once

#include <chrono>
#include <string>
#include <string_view>
#include <vector>

namespace crowddrone::server::mturk {

/// One header as it will be sent. Names compare case-insensitively.
struct Header {
  std::string name;
  std::string value;
};

/// An HTTP request to be signed, in the form it goes on the wire.
struct Request {
  std::string method;           ///< "POST"
  std::string path;             ///< the request target before '?', as sent: "/"
  std::string query;            ///< after '?' (without it), as sent; "" for none
  std::vector<Header> headers;  ///< in order; a name may repeat
  std::string body;             ///< the exact bytes of the payload
};

/// What every AWS tool calls credentials. session_token is empty for
/// long-term keys; when set, sign() adds it as X-Amz-Security-Token.
struct Credentials {
  std::string access_key_id;
  std::string secret_access_key;
  std::string session_token;
};

/// The credential scope: where and for what the signature is valid.
struct Scope {
  std::string region;   ///< "us-east-1"
  std::string service;  ///< "mturk-requester"
};

/// The request's canonical form (SigV4 task 1), every header of the request
/// signed except Authorization:
///  - path: "." and ".." segments resolved and empty segments dropped (every
///    service but S3 normalises), a trailing '/' kept, then every byte but
///    RFC 3986 unreserved characters and '/' encoded as %XX; so a path that is
///    already percent-encoded is encoded a second time, as AWS expects;
///  - query: split at '&', each name and value percent-decoded then encoded
///    (unreserved kept, everything else %XX uppercase; '+' is a literal plus,
///    write a space as %20), sorted by name then value, "name=" when no value;
///  - headers: names lowercased and sorted; each value trimmed and runs of
///    spaces and tabs collapsed to one; a value with line breaks (obs-fold)
///    becomes its lines joined with ',' (what the suite expects); a repeated
///    name has its values joined with ',' in order;
///  - the payload's SHA-256 in lowercase hex.
/// Throws std::invalid_argument if the method is empty, the path does not
/// start with '/' (an empty path is "/"), a header name is empty or not an
/// HTTP token, or there is no Host header.
std::string canonical_request(const Request& request);

/// The string to sign (task 2) for `canonical_request` at `amz_time`
/// ("YYYYMMDDTHHMMSSZ", UTC). Throws std::invalid_argument on a malformed
/// time or an empty region or service.
std::string string_to_sign(std::string_view canonical_request, const Scope& scope,
                           std::string_view amz_time);

/// The signature (task 3): lowercase hex HMAC-SHA256 of `string_to_sign`
/// under the key derived from the secret, the date of `amz_time` and `scope`.
/// Throws std::invalid_argument as string_to_sign() does, or if the secret is
/// empty; std::runtime_error if OpenSSL fails. session_token is not used.
std::string signature(const Credentials& credentials, const Scope& scope, std::string_view amz_time,
                      std::string_view string_to_sign);

/// The Authorization header's value for `request` exactly as it is now (its
/// X-Amz-Date and any X-Amz-Security-Token must already be in it):
/// "AWS4-HMAC-SHA256 Credential=AKID/DATE/REGION/SERVICE/aws4_request,
/// SignedHeaders=a;b, Signature=HEX". Throws as the steps above do.
std::string authorization_header(const Request& request, const Credentials& credentials,
                                 const Scope& scope, std::string_view amz_time);

/// Signs `request` in place: sets X-Amz-Date to `amz_time` and, when the
/// credentials have a session token, X-Amz-Security-Token (both signed, as the
/// AWS SDKs do); then sets Authorization. A header that is already present is
/// replaced where it stands, so signing twice gives the same request. Add
/// headers a proxy may rewrite (Connection, User-Agent) after signing, or not
/// at all. On an exception the request is unchanged.
void sign(Request& request, const Credentials& credentials, const Scope& scope,
          std::string_view amz_time);

/// `t` as SigV4's time stamp, "YYYYMMDDTHHMMSSZ" in UTC (seconds truncated).
std::string amz_time(std::chrono::system_clock::time_point t);

}  // namespace crowddrone::server::mturk
