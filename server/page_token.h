// The store's page tokens (AIP-158): opaque to clients, checked, and bound to the request's
// filter. A token is web-safe base64 of
//   version (1 byte) | kind (1 byte) | filter fingerprint (8) | cursor values (8 each) |
//   FnvBytes of everything before (8), integers little-endian,
// so a garbled token, one of another list, and one issued for another filter are each refused
// with their own InvalidArgument("page_token: ...").
#ifndef ALICEBENCH_SERVER_PAGE_TOKEN_H_
#define ALICEBENCH_SERVER_PAGE_TOKEN_H_

#include <cstdint>
#include <string>
#include <vector>

#include "absl/status/status.h"

namespace alicebench {

// `kind` names the list ('J' jobs, 'T' trials); `filter` fingerprints the request's filter.
std::string EncodePageToken(char kind, uint64_t filter, const std::vector<int64_t>& cursor);

// Fills `cursor`, whose size says how many values the token holds.
absl::Status DecodePageToken(const std::string& token, char kind, uint64_t filter,
                             std::vector<int64_t>* cursor);

}  // namespace alicebench

#endif  // ALICEBENCH_SERVER_PAGE_TOKEN_H_
