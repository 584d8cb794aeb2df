"""The full car on the road: its roads, its CVODES simulation and its ride (model.md section 9).

:mod:`.roads` gives the four corners' road inputs (the rear wheels delayed by
the wheelbase over the speed; left and right tracks equal, shifted in phase or
independent), :mod:`.simulate` integrates :func:`airspring.physics.full_car.build_full_car`
over such a road with CVODES, :mod:`.ride` measures the ride. The rest of the
package (the identification of the full car) lives in the other modules of this
package. Nothing is imported here: ``from airspring.car.roads import car_road``.
"""
