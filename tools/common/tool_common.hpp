// What every command-line program shares: error reporting, table printing and --json files.
#pragma once

#include <functional>
#include <nlohmann/json_fwd.hpp>
#include <string>
#include <vector>

#include "runtime/context.hpp"
#include "runtime/device.hpp"

namespace jaguar::tools {

/// Runs a program's body: exceptions become "<program>: error: <message>" and exit code 1.
int runMain(const char* program, const std::function<int()>& body);

/// Throws when validation is on and the layer reported anything: a program run under
/// JAGUAR_VK_VALIDATION=1 (as the tests do) must be clean.
void requireCleanValidation(Context& context);

/// Prints rows as an aligned plain-text table (first row is the header).
void printTable(const std::vector<std::vector<std::string>>& rows);

/// Median of a sample (the mean of the two middle values for an even count; 0 if empty).
double median(std::vector<double> values);

/// Writes `j` to the file `path`, indented by 2 (throws std::runtime_error when it cannot).
void writeJson(const std::string& path, const nlohmann::json& j);

/// "12.3" with the given number of decimals.
std::string fixed(double value, int decimals);

/// One CSV field (RFC 4180): as it is, or in double quotes (its quotes doubled) where it holds a
/// comma, a quote or a line break.
std::string csvField(const std::string& s);

/// "llvmpipe (LLVM 15.0.6, 256 bits), CPU, Vulkan 1.3.230"
std::string describe(const DeviceInfo& device);

}  // namespace jaguar::tools
