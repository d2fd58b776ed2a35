<additional>
    <route id="main" edges="main_in accel main_out"/>
    <route id="ramp" edges="ramp accel main_out"/>
    <route id="depot" edges="depot"/>
</additional>
