"""The method's online half: the error grid, SE(3), the estimated error space, the success probability,
distribution adapters and the acceptance-map store."""
