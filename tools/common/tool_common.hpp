// What every command-line program shares: error reporting and table printing.
#pragma once

#include <functional>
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

/// A JSON string literal: quoted, with quotes, backslashes and control characters escaped.
std::string jsonString(const std::string& s);

/// "12.3" with the given number of decimals.
std::string fixed(double value, int decimals);

/// "llvmpipe (LLVM 15.0.6, 256 bits), CPU, Vulkan 1.3.230"
std::string describe(const DeviceInfo& device);

}  // namespace jaguar::tools
