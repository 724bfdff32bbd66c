"""The paper's two regime maps, dense, with simulations behind them
(``dropswell regime-map``): ``regime_map`` computes and stores them,
``figures`` draws them. Method: docs/parts/regime-map.md."""
