"""The guidance modules' per-process cache (aeroassist._cache.BoundedCache)."""

from aeroassist._cache import BoundedCache


def test_an_object_is_built_once_and_the_cache_empties_past_its_size():
    built = []

    def build(key):
        def make():
            built.append(key)
            return [key]

        return make

    cache = BoundedCache(size=2)
    first = cache.get("a", build("a"))
    assert cache.get("a", build("a")) is first and built == ["a"]
    for key in "bc":
        cache.get(key, build(key))
    assert len(cache) == 3 and built == ["a", "b", "c"]
    cache.get("d", build("d"))  # more than `size` held: emptied, then "d" kept
    assert len(cache) == 1 and cache.get("d", build("d")) == ["d"] and built[-1] == "d"
    assert cache.get("a", build("a")) is not first and built[-1] == "a"
    cache.clear()
    assert len(cache) == 0
