# The MTurk requester API: the AWS Signature Version 4 signer (the client
# follows). No sockets here yet; HMAC-SHA256 and SHA-256 from OpenSSL.
find_package(OpenSSL REQUIRED)
add_library(crowddrone_mturk
  sigv4.cpp sigv4.hpp)
add_library(crowddrone::mturk ALIAS crowddrone_mturk)
target_include_directories(crowddrone_mturk PUBLIC ${PROJECT_SOURCE_DIR})
target_link_libraries(crowddrone_mturk PRIVATE OpenSSL::Crypto crowddrone_warnings)
