// Recording and submitting work: dispatches, copies and fills into one command buffer,
// with the barriers their buffer accesses need, one submission, a fence and timestamps.
#pragma once

#include <chrono>
#include <cstdint>
#include <initializer_list>
#include <string>
#include <type_traits>
#include <unordered_map>
#include <vector>

#include "runtime/buffer.hpp"
#include "runtime/kernel.hpp"
#include "runtime/vk.hpp"

namespace jaguar {

class Context;

/// Device time between two timestamps: `label` names the work that ended at the later one.
struct StageTime {
  std::string label;
  double ms = 0;
};

/// Adds `add` into `total` by label (new labels appended, in first-seen order): the times of
/// a call made of several submissions.
void accumulateStageTimes(std::vector<StageTime>& total, const std::vector<StageTime>& add);

/// Host milliseconds since t0 (the host-clock stage times).
inline double msSince(std::chrono::steady_clock::time_point t0) {
  return std::chrono::duration<double, std::milli>(std::chrono::steady_clock::now() - t0).count();
}

/// Inserts the pipeline barriers a sequence of commands needs, from what each command reads
/// and writes. Whole buffers are tracked; one global memory barrier covers each hazard.
class BarrierTracker {
 public:
  struct Use {
    VkBuffer buffer;
    VkPipelineStageFlags stage;
    VkAccessFlags access;
    bool write;
  };
  struct Barrier {
    VkPipelineStageFlags src_stages = 0, dst_stages = 0;
    VkAccessFlags src_access = 0, dst_access = 0;
    bool needed() const { return src_stages != 0; }
  };
  /// The barrier to record before a command with these uses (not needed() = none); then
  /// takes the uses into account.
  Barrier before(std::initializer_list<Use> uses) { return before(std::vector<Use>(uses)); }
  Barrier before(const std::vector<Use>& uses);
  /// Everything recorded so far has completed and is visible (after a full barrier).
  void reset() { state_.clear(); }

 private:
  struct State {
    VkPipelineStageFlags write_stages = 0;
    VkAccessFlags write_access = 0;
    VkPipelineStageFlags read_stages = 0;     ///< reads since the last write
    VkPipelineStageFlags visible_stages = 0;  ///< stages the last write was made visible to
    VkAccessFlags visible_access = 0;
  };
  std::unordered_map<VkBuffer, State> state_;
};

/// One command buffer with its fence, descriptor pool and timestamp queries.
/// Record between begin() and submit(); wait() before reading results or recording again.
/// Barriers between dependent commands are inserted automatically from the kernels'
/// declared binding access; barrier() adds a full one by hand. Not thread-safe: use one
/// Sequence per thread (they share the queue safely through the Context).
class Sequence {
 public:
  explicit Sequence(Context& context, uint32_t max_timestamps = 64);
  ~Sequence();
  Sequence(const Sequence&) = delete;
  Sequence& operator=(const Sequence&) = delete;

  /// Starts recording; waits for the previous submission first if there is one.
  void begin();

  /// Records a dispatch. `bindings` must match the kernel's bindings; each range must fit
  /// the device's maxStorageBufferRange and offset alignment (DeviceLimitError otherwise).
  void dispatch(const Kernel& kernel, std::initializer_list<BufferRange> bindings, Groups groups,
                const void* push = nullptr, uint32_t push_bytes = 0);
  template <class P>
  void dispatch(const Kernel& kernel, std::initializer_list<BufferRange> bindings, Groups groups,
                const P& push) {
    static_assert(std::is_trivially_copyable_v<P>);
    dispatch(kernel, bindings, groups, &push, sizeof(P));
  }

  /// Records a dispatch whose workgroup counts (3 x uint32, VkDispatchIndirectCommand) the
  /// device reads from `args` when it runs: counts never travel to the host.
  void dispatchIndirect(const Kernel& kernel, std::initializer_list<BufferRange> bindings, BufferRange args,
                        const void* push = nullptr, uint32_t push_bytes = 0);
  template <class P>
  void dispatchIndirect(const Kernel& kernel, std::initializer_list<BufferRange> bindings, BufferRange args,
                        const P& push) {
    static_assert(std::is_trivially_copyable_v<P>);
    dispatchIndirect(kernel, bindings, args, &push, sizeof(P));
  }

  /// Fills a range with a repeated 32-bit value (size and offset multiples of 4).
  void fill(BufferRange range, uint32_t value);
  /// Copies src to dst (sizes: the smaller of the two ranges).
  void copy(BufferRange src, BufferRange dst);
  /// A full barrier between everything before and everything after.
  void barrier();
  /// Marks the time when all work recorded so far has finished; the interval since the
  /// previous mark is reported under `label`.
  void timestamp(const std::string& label);

  /// Ends recording and submits (returns at once).
  void submit();
  /// Submits the commands of the last begin() .. submit() again, as they were recorded: the
  /// same dispatches over the same buffer ranges, for work repeated on new contents of those
  /// buffers without recording it anew (returns at once; wait() as after submit()). Throws
  /// VulkanError while recording or before anything was submitted.
  void resubmit();
  /// Whether resubmit() can run: something was submitted since the last begin().
  bool canResubmit() const { return phase_ != Phase::Recording && recorded_; }
  /// Waits for the submission to finish and reads the timestamps.
  void wait();
  /// submit() then wait().
  void eval() {
    submit();
    wait();
  }

  /// Device times between consecutive timestamp() marks of the last finished submission.
  /// Empty when the queue has no timestamps.
  const std::vector<StageTime>& stageTimes() const { return stage_times_; }
  /// With timeEachDispatch: each dispatch's device time (since the mark before it), labelled
  /// with its kernel's name and specialization constants ("name(c3,c4,...)"), in order.
  const std::vector<StageTime>& dispatchTimes() const { return dispatch_times_; }
  /// Whether every dispatch recorded from the next begin() on is followed by a timestamp
  /// (dispatchTimes), for per-kernel profiles; stageTimes() stay those of timestamp()'s marks.
  /// The marks serialise the dispatches on drivers that would overlap them. Grows the query
  /// pool to kEachDispatchTimestamps on first use; call between submissions.
  void timeEachDispatch(bool on);
  static constexpr uint32_t kEachDispatchTimestamps = 1024;
  /// Raw mark times in ns, relative to the first mark.
  const std::vector<double>& markTimesNs() const { return mark_ns_; }
  bool timestampsSupported() const { return query_pool_ != VK_NULL_HANDLE; }

  /// Commands recorded since begin(), and barriers among them (for tests and benchmarks).
  uint32_t dispatchCount() const { return dispatches_; }
  uint32_t barrierCount() const { return barriers_; }

  /// For tests that prove the validation layer catches missing barriers: when false,
  /// no barriers are inserted automatically. Never turn off in real code.
  void setAutomaticBarriers(bool on) { automatic_barriers_ = on; }

 private:
  enum class Phase { Idle, Recording, Submitted };
  void requireRecording(const char* what) const;
  void launch();  ///< submits commands_ with the fence (submit, resubmit)
  VkDescriptorSet bind(const Kernel& kernel, std::initializer_list<BufferRange> bindings,
                       std::vector<BarrierTracker::Use>& uses);
  void record(const BarrierTracker::Barrier& b);
  void recordUses(const std::vector<BarrierTracker::Use>& uses);
  void pushAndBind(const Kernel& kernel, VkDescriptorSet set, const void* push, uint32_t push_bytes);
  void mark(const std::string& label, bool dispatch);  ///< a timestamp (timestamp, timeEachDispatch)
  void afterDispatch(const Kernel& kernel);
  void createQueryPool(uint32_t count);  ///< replaces query_pool_ (none while commands use it)
  VkDescriptorPool newPool();

  Context& context_;
  VkCommandPool command_pool_ = VK_NULL_HANDLE;
  VkCommandBuffer commands_ = VK_NULL_HANDLE;
  VkFence fence_ = VK_NULL_HANDLE;
  std::vector<VkDescriptorPool> pools_;
  std::vector<VkBufferView> views_;  ///< of Access::Texels bindings, kept until the next begin()
  size_t pool_in_use_ = 0;
  VkQueryPool query_pool_ = VK_NULL_HANDLE;
  uint32_t max_timestamps_;
  std::vector<std::string> mark_labels_;
  std::vector<bool> mark_is_dispatch_;  ///< per mark: timeEachDispatch's (else timestamp()'s)
  bool time_each_ = false;
  std::vector<StageTime> dispatch_times_;
  std::vector<double> mark_ns_;
  std::vector<StageTime> stage_times_;
  BarrierTracker tracker_;
  bool automatic_barriers_ = true;
  bool wrote_ = false;
  bool recorded_ = false;  ///< commands_ holds a whole recording (for resubmit)
  uint32_t dispatches_ = 0, barriers_ = 0;
  Phase phase_ = Phase::Idle;
};

}  // namespace jaguar
