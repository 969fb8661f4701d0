// Where the requester's AWS credentials come from, found the way every AWS
// tool finds them: AWS_ACCESS_KEY_ID and AWS_SECRET_ACCESS_KEY (with
// AWS_SESSION_TOKEN) in the environment; else the profile (--profile, else
// AWS_PROFILE, else "default") of the shared credentials file
// (AWS_SHARED_CREDENTIALS_FILE, else ~/.aws/credentials).
//
// Workload: once per command. Secrets never appear in an exception's text:
// errors name the variable, the file and the profile, never a value.
#pragma once

#include <optional>
#include <stdexcept>
#include <string>
#include <string_view>

#include "server/mturk/sigv4.hpp"

namespace crowddrone::server::mturk {

struct CredentialsError : std::runtime_error {
  using std::runtime_error::runtime_error;
};

/// Found credentials and where they came from ("environment", or
/// "profile 'NAME' in FILE"), for messages.
struct FoundCredentials {
  Credentials credentials;
  std::string source;
};

/// The credentials as an AWS tool finds them. `profile` is the --profile
/// option when given (it wins over AWS_PROFILE; an explicit profile also
/// wins over the environment's keys, as in the AWS CLI). Throws
/// CredentialsError saying what was looked for when nothing is found, when
/// only one of the key pair is set, or when the profile lacks a key.
FoundCredentials find_credentials(const std::optional<std::string>& profile = std::nullopt);

/// The profile `profile` of a shared credentials file's text (INI: "[name]"
/// sections of "key = value" lines; '#' and ';' start comments; keys
/// aws_access_key_id, aws_secret_access_key, aws_session_token). `where`
/// names the file in errors. Throws CredentialsError when the profile is
/// missing or lacks a key.
Credentials parse_credentials_file(std::string_view text, std::string_view profile,
                                   std::string_view where);

}  // namespace crowddrone::server::mturk
