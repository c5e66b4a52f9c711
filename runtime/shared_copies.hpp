// Device copies of immutable host data, one per key while any user holds it: a server's
// recognizers share one copy of a vocabulary or of an index's descriptors per context.
#pragma once

#include <map>
#include <memory>
#include <mutex>

namespace jaguar {

template <class Key, class T>
class SharedCopies {
 public:
  /// The live copy for `key`, or make() (which uploads it) when none lives. Thread-safe; makes
  /// one copy at a time.
  template <class Make>
  std::shared_ptr<const T> get(const Key& key, Make&& make) {
    std::lock_guard lock(mutex_);
    for (auto it = copies_.begin(); it != copies_.end();)
      it = it->second.expired() ? copies_.erase(it) : std::next(it);
    if (auto live = copies_[key].lock()) return live;
    std::shared_ptr<const T> made = make();
    copies_[key] = made;
    return made;
  }

 private:
  std::mutex mutex_;
  std::map<Key, std::weak_ptr<const T>> copies_;
};

}  // namespace jaguar
