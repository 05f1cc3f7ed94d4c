"""The VGX's functional units, one module each, upstream to downstream: geometry_engine, vertex_reorganizer,
poly_engine, area_engine, span_processor, image_engine."""
