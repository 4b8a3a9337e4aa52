<?xml version='1.0' encoding='UTF-8'?>
<commonRoad timeStepSize="0.1" commonRoadVersion="2020a" author="Markus Koschi, Sebastian Lutz, Marat Faizov, Matthias Althoff" affiliation="Technical University of Munich, Germany" source="Next Generation Simulation (NGSIM) and OpenStreetMaps (OSM)" benchmarkID="USA_Peach-3_3_I-1-1" date="2020-12-18">
  <location>
    <geoNameId>-999</geoNameId>
    <gpsLatitude>999</gpsLatitude>
    <gpsLongitude>999</gpsLongitude>
  </location>
  <scenarioTags>
    <urban/>
    <intersection/>
    <oncoming_traffic/>
    <multi_lane/>
    <comfort/>
    <lane_change/>
    <turn_right/>
    <speed_limit/>
  </scenarioTags>
  <lanelet id="43163">
    <leftBound>
      <point>
        <x>-15.1963</x>
        <y>56.8919</y>
      </point>
      <point>
        <x>-14.4606</x>
        <y>45.1765</y>
      </point>
    </leftBound>
    <rightBound>
      <point>
        <x>-18.2615</x>
        <y>56.7789</y>
      </point>
      <point>
        <x>-17.628</x>
        <y>45.0863</y>
      </point>
    </rightBound>
    <successor ref="43479"/>
    <adjacentLeft ref="43167" drivingDir="opposite"/>
    <adjacentRight ref="43165" drivingDir="same"/>
    <laneletType>unknown</laneletType>
    <trafficSignRef ref="43789"/>
  </lanelet>
  <lanelet id="43165">
    <leftBound>
      <point>
        <x>-18.2615</x>
        <y>56.7789</y>
      </point>
      <point>
        <x>-17.628</x>
        <y>45.0863</y>
      </point>
    </leftBound>
    <rightBound>
      <point>
        <x>-21.0155</x>
        <y>56.7414</y>
      </point>
      <point>
        <x>-20.2052</x>
        <y>45.0129</y>
      </point>
    </rightBound>
    <successor ref="43481"/>
    <successor ref="43505"/>
    <adjacentLeft ref="43163" drivingDir="same"/>
    <laneletType>unknown</laneletType>
    <trafficSignRef ref="43790"/>
  </lanelet>
  <lanelet id="43167">
    <leftBound>
      <point>
        <x>-14.4606</x>
        <y>45.1765</y>
      </point>
      <point>
        <x>-15.1963</x>
        <y>56.8919</y>
      </point>
    </leftBound>
    <rightBound>
      <point>
        <x>-11.1694</x>
        <y>45.2703</y>
      </point>
      <point>
        <x>-11.9624</x>
        <y>57.0111</y>
      </point>
    </rightBound>
    <predecessor ref="43483"/>
    <predecessor ref="43595"/>
    <adjacentLeft ref="43163" drivingDir="opposite"/>
    <adjacentRight ref="43169" drivingDir="same"/>
    <laneletType>unknown</laneletType>
    <trafficSignRef ref="43791"/>
  </lanelet>
  <lanelet id="43169">
    <leftBound>
      <point>
        <x>-11.1694</x>
        <y>45.2703</y>
      </point>
      <point>
        <x>-11.9624</x>
        <y>57.0111</y>
      </point>
    </leftBound>
    <rightBound>
      <point>
        <x>-7.9716</x>
        <y>45.3614</y>
      </point>
      <point>
        <x>-8.8485</x>
        <y>57.1259</y>
      </point>
    </rightBound>
    <predecessor ref="43485"/>
    <adjacentLeft ref="43167" drivingDir="same"/>
    <adjacentRight ref="43171" drivingDir="same"/>
    <laneletType>unknown</laneletType>
    <trafficSignRef ref="43792"/>
  </lanelet>
  <lanelet id="43171">
    <leftBound>
      <point>
        <x>-7.9716</x>
        <y>45.3614</y>
      </point>
      <point>
        <x>-8.8485</x>
        <y>57.1259</y>
      </point>
    </leftBound>
    <rightBound>
      <point>
        <x>-5.4409</x>
        <y>45.4335</y>
      </point>
      <point>
        <x>-6.0891</x>
        <y>57.2136</y>
      </point>
    </rightBound>
    <predecessor ref="43487"/>
    <predecessor ref="43507"/>
    <adjacentLeft ref="43169" drivingDir="same"/>
    <laneletType>unknown</laneletType>
    <trafficSignRef ref="43793"/>
  </lanelet>
  <lanelet id="43197">
    <leftBound>
      <point>
        <x>-13.1771</x>
        <y>25.2213</y>
      </point>
      <point>
        <x>-12.8884</x>
        <y>14.7834</y>
      </point>
      <point>
        <x>-12.5997</x>
        <y>4.3454</y>
      </point>
    </leftBound>
    <rightBound>
      <point>
        <x>-16.2798</x>
        <y>25.1477</y>
      </point>
      <point>
        <x>-15.996</x>
        <y>14.7071</y>
      </point>
      <point>
        <x>-15.7122</x>
        <y>4.2664</y>
      </point>
    </rightBound>
    <predecessor ref="43489"/>
    <predecessor ref="43597"/>
    <successor ref="43201"/>
    <adjacentLeft ref="43243" drivingDir="opposite"/>
    <adjacentRight ref="43199" drivingDir="same"/>
    <laneletType>unknown</laneletType>
    <trafficSignRef ref="43794"/>
  </lanelet>
  <lanelet id="43199">
    <leftBound>
      <point>
        <x>-16.2798</x>
        <y>25.1477</y>
      </point>
      <point>
        <x>-15.996</x>
        <y>14.7071</y>
      </point>
      <point>
        <x>-15.7122</x>
        <y>4.2664</y>
      </point>
    </leftBound>
    <rightBound>
      <point>
        <x>-19.0426</x>
        <y>25.0821</y>
      </point>
      <point>
        <x>-18.8511</x>
        <y>14.6369</y>
      </point>
      <point>
        <x>-18.6596</x>
        <y>4.1916</y>
      </point>
    </rightBound>
    <predecessor ref="43491"/>
    <predecessor ref="43511"/>
    <successor ref="43203"/>
    <adjacentLeft ref="43197" drivingDir="same"/>
    <laneletType>unknown</laneletType>
    <trafficSignRef ref="43795"/>
  </lanelet>
  <lanelet id="43201">
    <leftBound>
      <point>
        <x>-12.5997</x>
        <y>4.3454</y>
      </point>
      <point>
        <x>-12.3542</x>
        <y>-5.026</y>
      </point>
      <point>
        <x>-12.1086</x>
        <y>-14.3973</y>
      </point>
    </leftBound>
    <rightBound>
      <point>
        <x>-15.7122</x>
        <y>4.2664</y>
      </point>
      <point>
        <x>-15.4795</x>
        <y>-5.0605</y>
      </point>
      <point>
        <x>-15.2468</x>
        <y>-14.3874</y>
      </point>
    </rightBound>
    <predecessor ref="43197"/>
    <successor ref="43205"/>
    <adjacentLeft ref="43237" drivingDir="opposite"/>
    <adjacentRight ref="43203" drivingDir="same"/>
    <laneletType>unknown</laneletType>
    <trafficSignRef ref="43797"/>
  </lanelet>
  <lanelet id="43203">
    <leftBound>
      <point>
        <x>-15.7122</x>
        <y>4.2664</y>
      </point>
      <point>
        <x>-15.4795</x>
        <y>-5.0605</y>
      </point>
      <point>
        <x>-15.2468</x>
        <y>-14.3874</y>
      </point>
    </leftBound>
    <rightBound>
      <point>
        <x>-18.6596</x>
        <y>4.1916</y>
      </point>
      <point>
        <x>-18.4764</x>
        <y>-5.0931</y>
      </point>
      <point>
        <x>-18.2931</x>
        <y>-14.3778</y>
      </point>
    </rightBound>
    <predecessor ref="43199"/>
    <predecessor ref="43453"/>
    <successor ref="43207"/>
    <adjacentLeft ref="43201" drivingDir="same"/>
    <laneletType>unknown</laneletType>
    <trafficSignRef ref="43798"/>
  </lanelet>
  <lanelet id="43205">
    <leftBound>
      <point>
        <x>-12.1086</x>
        <y>-14.3973</y>
      </point>
      <point>
        <x>-12.099</x>
        <y>-19.6913</y>
      </point>
      <point>
        <x>-12.0894</x>
        <y>-24.987</y>
      </point>
    </leftBound>
    <rightBound>
      <point>
        <x>-15.2468</x>
        <y>-14.3874</y>
      </point>
      <point>
        <x>-15.167</x>
        <y>-19.683</y>
      </point>
      <point>
        <x>-15.0872</x>
        <y>-24.9786</y>
      </point>
    </rightBound>
    <predecessor ref="43201"/>
    <successor ref="43209"/>
    <successor ref="43211"/>
    <adjacentLeft ref="43231" drivingDir="opposite"/>
    <adjacentRight ref="43207" drivingDir="same"/>
    <laneletType>unknown</laneletType>
    <trafficSignRef ref="43799"/>
  </lanelet>
  <lanelet id="43207">
    <leftBound>
      <point>
        <x>-15.2468</x>
        <y>-14.3874</y>
      </point>
      <point>
        <x>-15.167</x>
        <y>-19.683</y>
      </point>
      <point>
        <x>-15.0872</x>
        <y>-24.9786</y>
      </point>
    </leftBound>
    <rightBound>
      <point>
        <x>-18.2931</x>
        <y>-14.3778</y>
      </point>
      <point>
        <x>-18.1837</x>
        <y>-19.674</y>
      </point>
      <point>
        <x>-18.0742</x>
        <y>-24.9703</y>
      </point>
    </rightBound>
    <predecessor ref="43203"/>
    <successor ref="43213"/>
    <adjacentLeft ref="43205" drivingDir="same"/>
    <laneletType>unknown</laneletType>
    <trafficSignRef ref="43801"/>
  </lanelet>
  <lanelet id="43209">
    <leftBound>
      <point>
        <x>-12.0894</x>
        <y>-24.987</y>
      </point>
      <point>
        <x>-11.1496</x>
        <y>-37.4594</y>
      </point>
      <point>
        <x>-9.5694</x>
        <y>-51.5651</y>
      </point>
    </leftBound>
    <rightBound>
      <point>
        <x>-15.0872</x>
        <y>-24.9786</y>
      </point>
      <point>
        <x>-14.2613</x>
        <y>-37.2917</y>
      </point>
      <point>
        <x>-12.7851</x>
        <y>-51.491</y>
      </point>
    </rightBound>
    <predecessor ref="43205"/>
    <successor ref="43215"/>
    <adjacentLeft ref="43225" drivingDir="opposite"/>
    <adjacentRight ref="43211" drivingDir="same"/>
    <laneletType>unknown</laneletType>
    <trafficSignRef ref="43803"/>
  </lanelet>
  <lanelet id="43211">
    <leftBound>
      <point>
        <x>-12.0894</x>
        <y>-24.987</y>
      </point>
      <point>
        <x>-12.3838</x>
        <y>-37.3965</y>
      </point>
      <point>
        <x>-12.7851</x>
        <y>-51.491</y>
      </point>
    </leftBound>
    <rightBound>
      <point>
        <x>-15.0872</x>
        <y>-24.9786</y>
      </point>
      <point>
        <x>-15.378</x>
        <y>-37.2351</y>
      </point>
      <point>
        <x>-15.6899</x>
        <y>-51.426</y>
      </point>
    </rightBound>
    <predecessor ref="43205"/>
    <successor ref="43217"/>
    <adjacentLeft ref="43209" drivingDir="same"/>
    <adjacentRight ref="43213" drivingDir="same"/>
    <laneletType>unknown</laneletType>
    <trafficSignRef ref="43804"/>
  </lanelet>
  <lanelet id="43213">
    <leftBound>
      <point>
        <x>-15.0872</x>
        <y>-24.9786</y>
      </point>
      <point>
        <x>-15.378</x>
        <y>-37.2351</y>
      </point>
      <point>
        <x>-15.6899</x>
        <y>-51.426</y>
      </point>
    </leftBound>
    <rightBound>
      <point>
        <x>-18.0742</x>
        <y>-24.9703</y>
      </point>
      <point>
        <x>-18.3614</x>
        <y>-37.0764</y>
      </point>
      <point>
        <x>-18.6832</x>
        <y>-51.3561</y>
      </point>
    </rightBound>
    <predecessor ref="43207"/>
    <successor ref="43219"/>
    <adjacentLeft ref="43211" drivingDir="same"/>
    <laneletType>unknown</laneletType>
    <trafficSignRef ref="43805"/>
  </lanelet>
  <lanelet id="43215">
    <leftBound>
      <point>
        <x>-9.5694</x>
        <y>-51.5651</y>
      </point>
      <point>
        <x>-10.1786</x>
        <y>-63.2687</y>
      </point>
    </leftBound>
    <rightBound>
      <point>
        <x>-12.7851</x>
        <y>-51.491</y>
      </point>
      <point>
        <x>-13.392</x>
        <y>-63.1492</y>
      </point>
    </rightBound>
    <predecessor ref="43209"/>
    <adjacentLeft ref="43221" drivingDir="opposite"/>
    <adjacentRight ref="43217" drivingDir="same"/>
    <laneletType>unknown</laneletType>
    <trafficSignRef ref="43807"/>
  </lanelet>
  <lanelet id="43217">
    <leftBound>
      <point>
        <x>-12.7851</x>
        <y>-51.491</y>
      </point>
      <point>
        <x>-13.392</x>
        <y>-63.1492</y>
      </point>
    </leftBound>
    <rightBound>
      <point>
        <x>-15.6899</x>
        <y>-51.426</y>
      </point>
      <point>
        <x>-16.2946</x>
        <y>-63.0423</y>
      </point>
    </rightBound>
    <predecessor ref="43211"/>
    <adjacentLeft ref="43215" drivingDir="same"/>
    <adjacentRight ref="43219" drivingDir="same"/>
    <laneletType>unknown</laneletType>
    <trafficSignRef ref="43808"/>
  </lanelet>
  <lanelet id="43219">
    <leftBound>
      <point>
        <x>-15.6899</x>
        <y>-51.426</y>
      </point>
      <point>
        <x>-16.2946</x>
        <y>-63.0423</y>
      </point>
    </leftBound>
    <rightBound>
      <point>
        <x>-18.6832</x>
        <y>-51.3561</y>
      </point>
      <point>
        <x>-19.2858</x>
        <y>-62.9306</y>
      </point>
    </rightBound>
    <predecessor ref="43213"/>
    <adjacentLeft ref="43217" drivingDir="same"/>
    <laneletType>unknown</laneletType>
    <trafficSignRef ref="43809"/>
  </lanelet>
  <lanelet id="43221">
    <leftBound>
      <point>
        <x>-10.1786</x>
        <y>-63.2687</y>
      </point>
      <point>
        <x>-9.5694</x>
        <y>-51.5651</y>
      </point>
    </leftBound>
    <rightBound>
      <point>
        <x>-7.2239</x>
        <y>-63.3792</y>
      </point>
      <point>
        <x>-6.6125</x>
        <y>-51.6345</y>
      </point>
    </rightBound>
    <successor ref="43225"/>
    <successor ref="43227"/>
    <adjacentLeft ref="43215" drivingDir="opposite"/>
    <adjacentRight ref="43223" drivingDir="same"/>
    <laneletType>unknown</laneletType>
    <trafficSignRef ref="43810"/>
  </lanelet>
  <lanelet id="43223">
    <leftBound>
      <point>
        <x>-7.2239</x>
        <y>-63.3792</y>
      </point>
      <point>
        <x>-6.6125</x>
        <y>-51.6345</y>
      </point>
    </leftBound>
    <rightBound>
      <point>
        <x>-4.3642</x>
        <y>-63.4863</y>
      </point>
      <point>
        <x>-3.7507</x>
        <y>-51.702</y>
      </point>
    </rightBound>
    <successor ref="43229"/>
    <successor ref="43463"/>
    <adjacentLeft ref="43221" drivingDir="same"/>
    <laneletType>unknown</laneletType>
    <trafficSignRef ref="43811"/>
  </lanelet>
  <lanelet id="43225">
    <leftBound>
      <point>
        <x>-9.5694</x>
        <y>-51.5651</y>
      </point>
      <point>
        <x>-11.1496</x>
        <y>-37.4594</y>
      </point>
      <point>
        <x>-12.0894</x>
        <y>-24.987</y>
      </point>
    </leftBound>
    <rightBound>
      <point>
        <x>-6.6125</x>
        <y>-51.6345</y>
      </point>
      <point>
        <x>-8.1055</x>
        <y>-37.6235</y>
      </point>
      <point>
        <x>-8.8449</x>
        <y>-24.9961</y>
      </point>
    </rightBound>
    <predecessor ref="43221"/>
    <successor ref="43231"/>
    <adjacentLeft ref="43209" drivingDir="opposite"/>
    <adjacentRight ref="43227" drivingDir="same"/>
    <laneletType>unknown</laneletType>
    <trafficSignRef ref="43813"/>
  </lanelet>
  <lanelet id="43227">
    <leftBound>
      <point>
        <x>-9.5694</x>
        <y>-51.5651</y>
      </point>
      <point>
        <x>-9.1433</x>
        <y>-37.5726</y>
      </point>
      <point>
        <x>-8.8449</x>
        <y>-24.9961</y>
      </point>
    </leftBound>
    <rightBound>
      <point>
        <x>-6.6125</x>
        <y>-51.6345</y>
      </point>
      <point>
        <x>-6.2099</x>
        <y>-37.7272</y>
      </point>
      <point>
        <x>-5.9081</x>
        <y>-25.0043</y>
      </point>
    </rightBound>
    <predecessor ref="43221"/>
    <successor ref="43233"/>
    <adjacentLeft ref="43225" drivingDir="same"/>
    <adjacentRight ref="43229" drivingDir="same"/>
    <laneletType>unknown</laneletType>
    <trafficSignRef ref="43815"/>
  </lanelet>
  <lanelet id="43229">
    <leftBound>
      <point>
        <x>-6.6125</x>
        <y>-51.6345</y>
      </point>
      <point>
        <x>-6.2099</x>
        <y>-37.7272</y>
      </point>
      <point>
        <x>-5.9081</x>
        <y>-25.0043</y>
      </point>
    </leftBound>
    <rightBound>
      <point>
        <x>-3.7507</x>
        <y>-51.702</y>
      </point>
      <point>
        <x>-3.3813</x>
        <y>-37.8786</y>
      </point>
      <point>
        <x>-3.0761</x>
        <y>-25.0123</y>
      </point>
    </rightBound>
    <predecessor ref="43223"/>
    <successor ref="43235"/>
    <adjacentLeft ref="43227" drivingDir="same"/>
    <laneletType>unknown</laneletType>
    <trafficSignRef ref="43817"/>
  </lanelet>
  <lanelet id="43231">
    <leftBound>
      <point>
        <x>-12.0894</x>
        <y>-24.987</y>
      </point>
      <point>
        <x>-12.099</x>
        <y>-19.6913</y>
      </point>
      <point>
        <x>-12.1086</x>
        <y>-14.3973</y>
      </point>
    </leftBound>
    <rightBound>
      <point>
        <x>-8.8449</x>
        <y>-24.9961</y>
      </point>
      <point>
        <x>-8.8552</x>
        <y>-19.7016</y>
      </point>
      <point>
        <x>-8.8655</x>
        <y>-14.4076</y>
      </point>
    </rightBound>
    <predecessor ref="43225"/>
    <successor ref="43237"/>
    <adjacentLeft ref="43205" drivingDir="opposite"/>
    <adjacentRight ref="43233" drivingDir="same"/>
    <laneletType>unknown</laneletType>
    <trafficSignRef ref="43819"/>
  </lanelet>
  <lanelet id="43233">
    <leftBound>
      <point>
        <x>-8.8449</x>
        <y>-24.9961</y>
      </point>
      <point>
        <x>-8.8552</x>
        <y>-19.7016</y>
      </point>
      <point>
        <x>-8.8655</x>
        <y>-14.4076</y>
      </point>
    </leftBound>
    <rightBound>
      <point>
        <x>-5.9081</x>
        <y>-25.0043</y>
      </point>
      <point>
        <x>-5.8761</x>
        <y>-19.7101</y>
      </point>
      <point>
        <x>-5.8442</x>
        <y>-14.4172</y>
      </point>
    </rightBound>
    <predecessor ref="43227"/>
    <successor ref="43239"/>
    <adjacentLeft ref="43231" drivingDir="same"/>
    <adjacentRight ref="43235" drivingDir="same"/>
    <laneletType>unknown</laneletType>
    <trafficSignRef ref="43821"/>
  </lanelet>
  <lanelet id="43235">
    <leftBound>
      <point>
        <x>-5.9081</x>
        <y>-25.0043</y>
      </point>
      <point>
        <x>-5.8761</x>
        <y>-19.7101</y>
      </point>
      <point>
        <x>-5.8442</x>
        <y>-14.4172</y>
      </point>
    </leftBound>
    <rightBound>
      <point>
        <x>-3.0761</x>
        <y>-25.0123</y>
      </point>
      <point>
        <x>-3.0487</x>
        <y>-19.7192</y>
      </point>
      <point>
        <x>-3.0213</x>
        <y>-14.4261</y>
      </point>
    </rightBound>
    <predecessor ref="43229"/>
    <predecessor ref="43469"/>
    <successor ref="43241"/>
    <successor ref="43455"/>
    <adjacentLeft ref="43233" drivingDir="same"/>
    <laneletType>unknown</laneletType>
    <trafficSignRef ref="43823"/>
  </lanelet>
  <lanelet id="43237">
    <leftBound>
      <point>
        <x>-12.1086</x>
        <y>-14.3973</y>
      </point>
      <point>
        <x>-12.3542</x>
        <y>-5.026</y>
      </point>
      <point>
        <x>-12.5997</x>
        <y>4.3454</y>
      </point>
    </leftBound>
    <rightBound>
      <point>
        <x>-8.8655</x>
        <y>-14.4076</y>
      </point>
      <point>
        <x>-9.0958</x>
        <y>-4.9895</y>
      </point>
      <point>
        <x>-9.3261</x>
        <y>4.4285</y>
      </point>
    </rightBound>
    <predecessor ref="43231"/>
    <successor ref="43243"/>
    <adjacentLeft ref="43201" drivingDir="opposite"/>
    <adjacentRight ref="43239" drivingDir="same"/>
    <laneletType>unknown</laneletType>
    <trafficSignRef ref="43825"/>
  </lanelet>
  <lanelet id="43239">
    <leftBound>
      <point>
        <x>-8.8655</x>
        <y>-14.4076</y>
      </point>
      <point>
        <x>-9.0958</x>
        <y>-4.9895</y>
      </point>
      <point>
        <x>-9.3261</x>
        <y>4.4285</y>
      </point>
    </leftBound>
    <rightBound>
      <point>
        <x>-5.8442</x>
        <y>-14.4172</y>
      </point>
      <point>
        <x>-6.0863</x>
        <y>-4.9563</y>
      </point>
      <point>
        <x>-6.3284</x>
        <y>4.5046</y>
      </point>
    </rightBound>
    <predecessor ref="43233"/>
    <successor ref="43245"/>
    <adjacentLeft ref="43237" drivingDir="same"/>
    <adjacentRight ref="43241" drivingDir="same"/>
    <laneletType>unknown</laneletType>
    <trafficSignRef ref="43827"/>
  </lanelet>
  <lanelet id="43241">
    <leftBound>
      <point>
        <x>-5.8442</x>
        <y>-14.4172</y>
      </point>
      <point>
        <x>-6.0863</x>
        <y>-4.9563</y>
      </point>
      <point>
        <x>-6.3284</x>
        <y>4.5046</y>
      </point>
    </leftBound>
    <rightBound>
      <point>
        <x>-3.0213</x>
        <y>-14.4261</y>
      </point>
      <point>
        <x>-3.2576</x>
        <y>-4.9248</y>
      </point>
      <point>
        <x>-3.4939</x>
        <y>4.5766</y>
      </point>
    </rightBound>
    <predecessor ref="43235"/>
    <successor ref="43247"/>
    <adjacentLeft ref="43239" drivingDir="same"/>
    <laneletType>unknown</laneletType>
    <trafficSignRef ref="43829"/>
  </lanelet>
  <lanelet id="43243">
    <leftBound>
      <point>
        <x>-12.5997</x>
        <y>4.3454</y>
      </point>
      <point>
        <x>-12.8884</x>
        <y>14.7834</y>
      </point>
      <point>
        <x>-13.1771</x>
        <y>25.2213</y>
      </point>
    </leftBound>
    <rightBound>
      <point>
        <x>-9.3261</x>
        <y>4.4285</y>
      </point>
      <point>
        <x>-9.5938</x>
        <y>14.8643</y>
      </point>
      <point>
        <x>-9.8614</x>
        <y>25.3</y>
      </point>
    </rightBound>
    <predecessor ref="43237"/>
    <successor ref="43493"/>
    <adjacentLeft ref="43197" drivingDir="opposite"/>
    <adjacentRight ref="43245" drivingDir="same"/>
    <laneletType>unknown</laneletType>
    <trafficSignRef ref="43831"/>
  </lanelet>
  <lanelet id="43245">
    <leftBound>
      <point>
        <x>-9.3261</x>
        <y>4.4285</y>
      </point>
      <point>
        <x>-9.5938</x>
        <y>14.8643</y>
      </point>
      <point>
        <x>-9.8614</x>
        <y>25.3</y>
      </point>
    </leftBound>
    <rightBound>
      <point>
        <x>-6.3284</x>
        <y>4.5046</y>
      </point>
      <point>
        <x>-6.6156</x>
        <y>14.9374</y>
      </point>
      <point>
        <x>-6.9029</x>
        <y>25.3702</y>
      </point>
    </rightBound>
    <predecessor ref="43239"/>
    <successor ref="43495"/>
    <adjacentLeft ref="43243" drivingDir="same"/>
    <adjacentRight ref="43247" drivingDir="same"/>
    <laneletType>unknown</laneletType>
    <trafficSignRef ref="43832"/>
  </lanelet>
  <lanelet id="43247">
    <leftBound>
      <point>
        <x>-6.3284</x>
        <y>4.5046</y>
      </point>
      <point>
        <x>-6.6156</x>
        <y>14.9374</y>
      </point>
      <point>
        <x>-6.9029</x>
        <y>25.3702</y>
      </point>
    </leftBound>
    <rightBound>
      <point>
        <x>-3.4939</x>
        <y>4.5766</y>
      </point>
      <point>
        <x>-3.7842</x>
        <y>15.007</y>
      </point>
      <point>
        <x>-4.0745</x>
        <y>25.4374</y>
      </point>
    </rightBound>
    <predecessor ref="43241"/>
    <predecessor ref="43461"/>
    <successor ref="43497"/>
    <successor ref="43509"/>
    <adjacentLeft ref="43245" drivingDir="same"/>
    <laneletType>unknown</laneletType>
    <trafficSignRef ref="43833"/>
  </lanelet>
  <lanelet id="43451">
    <leftBound>
      <point>
        <x>-16.2798</x>
        <y>25.1477</y>
      </point>
      <point>
        <x>-16.3748</x>
        <y>21.3391</y>
      </point>
      <point>
        <x>-16.8408</x>
        <y>19.4664</y>
      </point>
      <point>
        <x>-17.8153</x>
        <y>18.148</y>
      </point>
      <point>
        <x>-19.2695</x>
        <y>16.9356</y>
      </point>
      <point>
        <x>-21.0727</x>
        <y>16.5832</y>
      </point>
      <point>
        <x>-27.3415</x>
        <y>16.4836</y>
      </point>
    </leftBound>
    <rightBound>
      <point>
        <x>-19.0426</x>
        <y>25.0821</y>
      </point>
      <point>
        <x>-19.0377</x>
        <y>21.0712</y>
      </point>
      <point>
        <x>-19.2924</x>
        <y>20.3118</y>
      </point>
      <point>
        <x>-19.6532</x>
        <y>19.6933</y>
      </point>
      <point>
        <x>-20.3108</x>
        <y>19.3249</y>
      </point>
      <point>
        <x>-21.0963</x>
        <y>19.0841</y>
      </point>
      <point>
        <x>-27.4028</x>
        <y>18.8945</y>
      </point>
    </rightBound>
    <predecessor ref="43491"/>
    <predecessor ref="43511"/>
    <laneletType>unknown</laneletType>
    <trafficSignRef ref="43846"/>
  </lanelet>
  <lanelet id="43453">
    <leftBound>
      <point>
        <x>-27.3085</x>
        <y>15.1854</y>
      </point>
      <point>
        <x>-21.059</x>
        <y>15.1344</y>
      </point>
      <point>
        <x>-19.2284</x>
        <y>14.8863</y>
      </point>
      <point>
        <x>-17.9856</x>
        <y>14.1824</y>
      </point>
      <point>
        <x>-17.2129</x>
        <y>13.3297</y>
      </point>
      <point>
        <x>-16.5865</x>
        <y>12.1443</y>
      </point>
      <point>
        <x>-15.9399</x>
        <y>8.6463</y>
      </point>
      <point>
        <x>-15.7122</x>
        <y>4.2664</y>
      </point>
    </leftBound>
    <rightBound>
      <point>
        <x>-27.2394</x>
        <y>12.4656</y>
      </point>
      <point>
        <x>-21.0335</x>
        <y>12.4264</y>
      </point>
      <point>
        <x>-20.0428</x>
        <y>12.1872</y>
      </point>
      <point>
        <x>-19.4529</x>
        <y>11.7357</y>
      </point>
      <point>
        <x>-19.1467</x>
        <y>11.1925</y>
      </point>
      <point>
        <x>-18.9946</x>
        <y>10.2163</y>
      </point>
      <point>
        <x>-18.7473</x>
        <y>8.1316</y>
      </point>
      <point>
        <x>-18.6596</x>
        <y>4.1916</y>
      </point>
    </rightBound>
    <successor ref="43203"/>
    <laneletType>unknown</laneletType>
    <trafficSignRef ref="43847"/>
  </lanelet>
  <lanelet id="43455">
    <leftBound>
      <point>
        <x>-5.8442</x>
        <y>-14.4172</y>
      </point>
      <point>
        <x>-5.86</x>
        <y>-11.3475</y>
      </point>
      <point>
        <x>-5.5417</x>
        <y>-8.5784</y>
      </point>
      <point>
        <x>-4.9157</x>
        <y>-6.1767</y>
      </point>
      <point>
        <x>-3.9188</x>
        <y>-4.5788</y>
      </point>
      <point>
        <x>-2.7203</x>
        <y>-3.4636</y>
      </point>
      <point>
        <x>0.018511</x>
        <y>-2.6415</y>
      </point>
    </leftBound>
    <rightBound>
      <point>
        <x>-3.0213</x>
        <y>-14.4261</y>
      </point>
      <point>
        <x>-2.9571</x>
        <y>-11.9273</y>
      </point>
      <point>
        <x>-2.7646</x>
        <y>-10.7002</y>
      </point>
      <point>
        <x>-2.4377</x>
        <y>-9.3459</y>
      </point>
      <point>
        <x>-1.9783</x>
        <y>-8.4298</y>
      </point>
      <point>
        <x>-1.1712</x>
        <y>-7.5784</y>
      </point>
      <point>
        <x>0.035172</x>
        <y>-6.8209</y>
      </point>
    </rightBound>
    <predecessor ref="43235"/>
    <successor ref="43457"/>
    <laneletType>unknown</laneletType>
    <trafficSignRef ref="43796"/>
  </lanelet>
  <lanelet id="43457">
    <leftBound>
      <point>
        <x>0.018511</x>
        <y>-2.6415</y>
      </point>
      <point>
        <x>6.2981</x>
        <y>-2.639</y>
      </point>
      <point>
        <x>12.5778</x>
        <y>-2.636</y>
      </point>
    </leftBound>
    <rightBound>
      <point>
        <x>0.035172</x>
        <y>-6.8209</y>
      </point>
      <point>
        <x>6.4064</x>
        <y>-6.8755</y>
      </point>
      <point>
        <x>12.7776</x>
        <y>-6.93</y>
      </point>
    </rightBound>
    <predecessor ref="43455"/>
    <adjacentLeft ref="43459" drivingDir="opposite"/>
    <laneletType>unknown</laneletType>
    <trafficSignRef ref="43838"/>
  </lanelet>
  <lanelet id="43459">
    <leftBound>
      <point>
        <x>12.5778</x>
        <y>-2.636</y>
      </point>
      <point>
        <x>6.2981</x>
        <y>-2.639</y>
      </point>
      <point>
        <x>0.018511</x>
        <y>-2.6415</y>
      </point>
    </leftBound>
    <rightBound>
      <point>
        <x>12.3666</x>
        <y>1.905</y>
      </point>
      <point>
        <x>6.1833</x>
        <y>1.9025</y>
      </point>
      <point>
        <x>0.0</x>
        <y>1.9</y>
      </point>
    </rightBound>
    <successor ref="43461"/>
    <adjacentLeft ref="43457" drivingDir="opposite"/>
    <laneletType>unknown</laneletType>
    <trafficSignRef ref="43839"/>
  </lanelet>
  <lanelet id="43461">
    <leftBound>
      <point>
        <x>0.018511</x>
        <y>-2.6415</y>
      </point>
      <point>
        <x>-2.4142</x>
        <y>-2.1287</y>
      </point>
      <point>
        <x>-3.6278</x>
        <y>-1.6426</y>
      </point>
      <point>
        <x>-4.7914</x>
        <y>-0.79531</y>
      </point>
      <point>
        <x>-5.478</x>
        <y>0.57533</y>
      </point>
      <point>
        <x>-6.145</x>
        <y>2.5236</y>
      </point>
      <point>
        <x>-6.3284</x>
        <y>4.5046</y>
      </point>
    </leftBound>
    <rightBound>
      <point>
        <x>0.0</x>
        <y>1.9</y>
      </point>
      <point>
        <x>-1.2097</x>
        <y>1.9351</y>
      </point>
      <point>
        <x>-1.8205</x>
        <y>2.0107</y>
      </point>
      <point>
        <x>-2.4607</x>
        <y>2.231</y>
      </point>
      <point>
        <x>-2.8903</x>
        <y>2.4792</y>
      </point>
      <point>
        <x>-3.3034</x>
        <y>2.9926</y>
      </point>
      <point>
        <x>-3.4939</x>
        <y>4.5766</y>
      </point>
    </rightBound>
    <predecessor ref="43459"/>
    <successor ref="43247"/>
    <laneletType>unknown</laneletType>
    <trafficSignRef ref="43800"/>
  </lanelet>
  <lanelet id="43463">
    <leftBound>
      <point>
        <x>-6.6125</x>
        <y>-51.6345</y>
      </point>
      <point>
        <x>-6.5461</x>
        <y>-49.8585</y>
      </point>
      <point>
        <x>-6.1566</x>
        <y>-46.9663</y>
      </point>
      <point>
        <x>-5.385</x>
        <y>-45.0463</y>
      </point>
      <point>
        <x>-3.8987</x>
        <y>-43.7422</y>
      </point>
      <point>
        <x>-2.2088</x>
        <y>-43.1133</y>
      </point>
      <point>
        <x>0.59783</x>
        <y>-43.0307</y>
      </point>
    </leftBound>
    <rightBound>
      <point>
        <x>-3.7507</x>
        <y>-51.702</y>
      </point>
      <point>
        <x>-3.6967</x>
        <y>-50.0348</y>
      </point>
      <point>
        <x>-3.5605</x>
        <y>-49.5386</y>
      </point>
      <point>
        <x>-3.3861</x>
        <y>-49.3198</y>
      </point>
      <point>
        <x>-3.1182</x>
        <y>-49.114</y>
      </point>
      <point>
        <x>-2.4761</x>
        <y>-48.9606</y>
      </point>
      <point>
        <x>0.41884</x>
        <y>-48.8119</y>
      </point>
    </rightBound>
    <predecessor ref="43223"/>
    <successor ref="43465"/>
    <laneletType>unknown</laneletType>
    <trafficSignRef ref="43802"/>
  </lanelet>
  <lanelet id="43465">
    <leftBound>
      <point>
        <x>0.59783</x>
        <y>-43.0307</y>
      </point>
      <point>
        <x>3.1171</x>
        <y>-43.1156</y>
      </point>
      <point>
        <x>5.6362</x>
        <y>-43.2029</y>
      </point>
    </leftBound>
    <rightBound>
      <point>
        <x>0.41884</x>
        <y>-48.8119</y>
      </point>
      <point>
        <x>2.9698</x>
        <y>-48.9326</y>
      </point>
      <point>
        <x>5.5209</x>
        <y>-49.0533</y>
      </point>
    </rightBound>
    <predecessor ref="43463"/>
    <adjacentLeft ref="43467" drivingDir="opposite"/>
    <laneletType>unknown</laneletType>
    <trafficSignRef ref="43841"/>
  </lanelet>
  <lanelet id="43467">
    <leftBound>
      <point>
        <x>5.6362</x>
        <y>-43.2028</y>
      </point>
      <point>
        <x>3.1171</x>
        <y>-43.1156</y>
      </point>
      <point>
        <x>0.59802</x>
        <y>-43.0281</y>
      </point>
    </leftBound>
    <rightBound>
      <point>
        <x>5.738</x>
        <y>-38.0373</y>
      </point>
      <point>
        <x>3.2491</x>
        <y>-37.915</y>
      </point>
      <point>
        <x>0.7602</x>
        <y>-37.7927</y>
      </point>
    </rightBound>
    <successor ref="43469"/>
    <adjacentLeft ref="43465" drivingDir="opposite"/>
    <laneletType>unknown</laneletType>
    <trafficSignRef ref="43842"/>
  </lanelet>
  <lanelet id="43469">
    <leftBound>
      <point>
        <x>0.59802</x>
        <y>-43.0281</y>
      </point>
      <point>
        <x>-2.1924</x>
        <y>-42.9002</y>
      </point>
      <point>
        <x>-4.4495</x>
        <y>-41.135</y>
      </point>
      <point>
        <x>-5.2789</x>
        <y>-39.001</y>
      </point>
      <point>
        <x>-5.7888</x>
        <y>-35.9929</y>
      </point>
      <point>
        <x>-5.8249</x>
        <y>-30.8387</y>
      </point>
      <point>
        <x>-5.9081</x>
        <y>-25.0043</y>
      </point>
    </leftBound>
    <rightBound>
      <point>
        <x>0.7602</x>
        <y>-37.7927</y>
      </point>
      <point>
        <x>-1.3235</x>
        <y>-37.5271</y>
      </point>
      <point>
        <x>-2.1738</x>
        <y>-36.8899</y>
      </point>
      <point>
        <x>-2.4451</x>
        <y>-35.8051</y>
      </point>
      <point>
        <x>-2.8633</x>
        <y>-33.827</y>
      </point>
      <point>
        <x>-3.0265</x>
        <y>-30.8837</y>
      </point>
      <point>
        <x>-3.0761</x>
        <y>-25.0123</y>
      </point>
    </rightBound>
    <predecessor ref="43467"/>
    <successor ref="43235"/>
    <laneletType>unknown</laneletType>
    <trafficSignRef ref="43806"/>
  </lanelet>
  <lanelet id="43471">
    <leftBound>
      <point>
        <x>-32.4854</x>
        <y>35.7235</y>
      </point>
      <point>
        <x>-27.7819</x>
        <y>35.7612</y>
      </point>
      <point>
        <x>-24.0708</x>
        <y>35.7104</y>
      </point>
    </leftBound>
    <rightBound>
      <point>
        <x>-32.4466</x>
        <y>32.9825</y>
      </point>
      <point>
        <x>-27.7436</x>
        <y>33.0235</y>
      </point>
      <point>
        <x>-24.0335</x>
        <y>33.0083</y>
      </point>
    </rightBound>
    <successor ref="43503"/>
    <successor ref="43511"/>
    <adjacentLeft ref="43473" drivingDir="opposite"/>
    <laneletType>unknown</laneletType>
    <trafficSignRef ref="43843"/>
  </lanelet>
  <lanelet id="43473">
    <leftBound>
      <point>
        <x>-24.0708</x>
        <y>35.7104</y>
      </point>
      <point>
        <x>-27.7819</x>
        <y>35.7612</y>
      </point>
      <point>
        <x>-32.4854</x>
        <y>35.7235</y>
      </point>
    </leftBound>
    <rightBound>
      <point>
        <x>-24.1063</x>
        <y>38.2186</y>
      </point>
      <point>
        <x>-27.8164</x>
        <y>38.2338</y>
      </point>
      <point>
        <x>-32.5194</x>
        <y>38.1929</y>
      </point>
    </rightBound>
    <predecessor ref="43505"/>
    <predecessor ref="43781"/>
    <adjacentLeft ref="43471" drivingDir="opposite"/>
    <laneletType>unknown</laneletType>
    <trafficSignRef ref="43845"/>
  </lanelet>
  <lanelet id="43475">
    <leftBound>
      <point>
        <x>2.6628</x>
        <y>35.628</y>
      </point>
      <point>
        <x>10.8428</x>
        <y>35.6159</y>
      </point>
      <point>
        <x>19.0251</x>
        <y>35.6005</y>
      </point>
      <point>
        <x>27.2028</x>
        <y>35.605</y>
      </point>
      <point>
        <x>35.3805</x>
        <y>35.6095</y>
      </point>
    </leftBound>
    <rightBound>
      <point>
        <x>2.686</x>
        <y>32.6277</y>
      </point>
      <point>
        <x>10.8635</x>
        <y>32.6322</y>
      </point>
      <point>
        <x>19.0411</x>
        <y>32.6367</y>
      </point>
      <point>
        <x>27.2187</x>
        <y>32.6412</y>
      </point>
      <point>
        <x>35.3963</x>
        <y>32.6457</y>
      </point>
    </rightBound>
    <predecessor ref="43499"/>
    <predecessor ref="43509"/>
    <adjacentLeft ref="43477" drivingDir="opposite"/>
    <laneletType>unknown</laneletType>
    <trafficSignRef ref="43852"/>
  </lanelet>
  <lanelet id="43477">
    <leftBound>
      <point>
        <x>35.3805</x>
        <y>35.6095</y>
      </point>
      <point>
        <x>27.2028</x>
        <y>35.605</y>
      </point>
      <point>
        <x>19.0251</x>
        <y>35.6005</y>
      </point>
      <point>
        <x>10.8428</x>
        <y>35.6159</y>
      </point>
      <point>
        <x>2.6628</x>
        <y>35.628</y>
      </point>
    </leftBound>
    <rightBound>
      <point>
        <x>35.365</x>
        <y>38.3787</y>
      </point>
      <point>
        <x>27.1871</x>
        <y>38.3741</y>
      </point>
      <point>
        <x>19.0092</x>
        <y>38.3696</y>
      </point>
      <point>
        <x>10.8313</x>
        <y>38.3651</y>
      </point>
      <point>
        <x>2.6535</x>
        <y>38.3606</y>
      </point>
    </rightBound>
    <successor ref="43501"/>
    <successor ref="43507"/>
    <adjacentLeft ref="43475" drivingDir="opposite"/>
    <laneletType>unknown</laneletType>
    <trafficSignRef ref="43854"/>
  </lanelet>
  <lanelet id="43479">
    <leftBound>
      <point>
        <x>-14.4606</x>
        <y>45.1765</y>
      </point>
      <point>
        <x>-14.2627</x>
        <y>41.6694</y>
      </point>
      <point>
        <x>-14.0817</x>
        <y>38.3667</y>
      </point>
    </leftBound>
    <rightBound>
      <point>
        <x>-17.628</x>
        <y>45.0863</y>
      </point>
      <point>
        <x>-17.4099</x>
        <y>41.6191</y>
      </point>
      <point>
        <x>-17.207</x>
        <y>38.2945</y>
      </point>
    </rightBound>
    <predecessor ref="43163"/>
    <successor ref="43517"/>
    <successor ref="43527"/>
    <adjacentLeft ref="43483" drivingDir="opposite"/>
    <adjacentRight ref="43481" drivingDir="same"/>
    <laneletType>unknown</laneletType>
    <trafficSignRef ref="43812"/>
  </lanelet>
  <lanelet id="43481">
    <leftBound>
      <point>
        <x>-17.628</x>
        <y>45.0863</y>
      </point>
      <point>
        <x>-17.4099</x>
        <y>41.6191</y>
      </point>
      <point>
        <x>-17.207</x>
        <y>38.2945</y>
      </point>
    </leftBound>
    <rightBound>
      <point>
        <x>-20.2052</x>
        <y>45.0129</y>
      </point>
      <point>
        <x>-20.001</x>
        <y>41.578</y>
      </point>
      <point>
        <x>-19.8121</x>
        <y>38.2858</y>
      </point>
    </rightBound>
    <predecessor ref="43165"/>
    <successor ref="43519"/>
    <adjacentLeft ref="43479" drivingDir="same"/>
    <laneletType>unknown</laneletType>
    <trafficSignRef ref="43814"/>
  </lanelet>
  <lanelet id="43483">
    <leftBound>
      <point>
        <x>-14.0817</x>
        <y>38.3667</y>
      </point>
      <point>
        <x>-14.2627</x>
        <y>41.6694</y>
      </point>
      <point>
        <x>-14.4606</x>
        <y>45.1765</y>
      </point>
    </leftBound>
    <rightBound>
      <point>
        <x>-10.7753</x>
        <y>38.3622</y>
      </point>
      <point>
        <x>-10.9641</x>
        <y>41.7218</y>
      </point>
      <point>
        <x>-11.1694</x>
        <y>45.2703</y>
      </point>
    </rightBound>
    <predecessor ref="43783"/>
    <successor ref="43167"/>
    <adjacentLeft ref="43479" drivingDir="opposite"/>
    <adjacentRight ref="43485" drivingDir="same"/>
    <laneletType>unknown</laneletType>
    <trafficSignRef ref="43816"/>
  </lanelet>
  <lanelet id="43485">
    <leftBound>
      <point>
        <x>-10.7753</x>
        <y>38.3622</y>
      </point>
      <point>
        <x>-10.9641</x>
        <y>41.7218</y>
      </point>
      <point>
        <x>-11.1694</x>
        <y>45.2703</y>
      </point>
    </leftBound>
    <rightBound>
      <point>
        <x>-7.6353</x>
        <y>38.3263</y>
      </point>
      <point>
        <x>-7.7958</x>
        <y>41.7725</y>
      </point>
      <point>
        <x>-7.9716</x>
        <y>45.3614</y>
      </point>
    </rightBound>
    <predecessor ref="43521"/>
    <successor ref="43169"/>
    <adjacentLeft ref="43483" drivingDir="same"/>
    <adjacentRight ref="43487" drivingDir="same"/>
    <laneletType>unknown</laneletType>
    <trafficSignRef ref="43818"/>
  </lanelet>
  <lanelet id="43487">
    <leftBound>
      <point>
        <x>-7.6353</x>
        <y>38.3263</y>
      </point>
      <point>
        <x>-7.7958</x>
        <y>41.7725</y>
      </point>
      <point>
        <x>-7.9716</x>
        <y>45.3614</y>
      </point>
    </leftBound>
    <rightBound>
      <point>
        <x>-4.9854</x>
        <y>38.3352</y>
      </point>
      <point>
        <x>-5.2055</x>
        <y>41.813</y>
      </point>
      <point>
        <x>-5.4409</x>
        <y>45.4335</y>
      </point>
    </rightBound>
    <predecessor ref="43523"/>
    <successor ref="43171"/>
    <adjacentLeft ref="43485" drivingDir="same"/>
    <laneletType>unknown</laneletType>
    <trafficSignRef ref="43820"/>
  </lanelet>
  <lanelet id="43489">
    <leftBound>
      <point>
        <x>-13.7506</x>
        <y>32.9537</y>
      </point>
      <point>
        <x>-13.4769</x>
        <y>29.1393</y>
      </point>
      <point>
        <x>-13.1771</x>
        <y>25.2213</y>
      </point>
    </leftBound>
    <rightBound>
      <point>
        <x>-16.8577</x>
        <y>33.0224</y>
      </point>
      <point>
        <x>-16.5772</x>
        <y>29.1288</y>
      </point>
      <point>
        <x>-16.2798</x>
        <y>25.1477</y>
      </point>
    </rightBound>
    <predecessor ref="43517"/>
    <successor ref="43197"/>
    <adjacentLeft ref="43493" drivingDir="opposite"/>
    <adjacentRight ref="43491" drivingDir="same"/>
    <laneletType>unknown</laneletType>
    <trafficSignRef ref="43822"/>
  </lanelet>
  <lanelet id="43491">
    <leftBound>
      <point>
        <x>-16.8577</x>
        <y>33.0224</y>
      </point>
      <point>
        <x>-16.5772</x>
        <y>29.1288</y>
      </point>
      <point>
        <x>-16.2798</x>
        <y>25.1477</y>
      </point>
    </leftBound>
    <rightBound>
      <point>
        <x>-19.5023</x>
        <y>33.0809</y>
      </point>
      <point>
        <x>-19.2714</x>
        <y>29.1183</y>
      </point>
      <point>
        <x>-19.0426</x>
        <y>25.0821</y>
      </point>
    </rightBound>
    <predecessor ref="43519"/>
    <successor ref="43199"/>
    <successor ref="43451"/>
    <adjacentLeft ref="43489" drivingDir="same"/>
    <laneletType>unknown</laneletType>
    <trafficSignRef ref="43824"/>
  </lanelet>
  <lanelet id="43493">
    <leftBound>
      <point>
        <x>-13.1771</x>
        <y>25.2213</y>
      </point>
      <point>
        <x>-13.4769</x>
        <y>29.1393</y>
      </point>
      <point>
        <x>-13.7506</x>
        <y>32.9537</y>
      </point>
    </leftBound>
    <rightBound>
      <point>
        <x>-9.8614</x>
        <y>25.3</y>
      </point>
      <point>
        <x>-10.1606</x>
        <y>29.1505</y>
      </point>
      <point>
        <x>-10.4488</x>
        <y>32.8807</y>
      </point>
    </rightBound>
    <predecessor ref="43243"/>
    <successor ref="43525"/>
    <successor ref="43783"/>
    <adjacentLeft ref="43489" drivingDir="opposite"/>
    <adjacentRight ref="43495" drivingDir="same"/>
    <laneletType>unknown</laneletType>
    <trafficSignRef ref="43826"/>
  </lanelet>
  <lanelet id="43495">
    <leftBound>
      <point>
        <x>-9.8614</x>
        <y>25.3</y>
      </point>
      <point>
        <x>-10.1606</x>
        <y>29.1505</y>
      </point>
      <point>
        <x>-10.4488</x>
        <y>32.8807</y>
      </point>
    </leftBound>
    <rightBound>
      <point>
        <x>-6.9029</x>
        <y>25.3702</y>
      </point>
      <point>
        <x>-7.1333</x>
        <y>29.1593</y>
      </point>
      <point>
        <x>-7.3479</x>
        <y>32.8121</y>
      </point>
    </rightBound>
    <predecessor ref="43245"/>
    <successor ref="43521"/>
    <adjacentLeft ref="43493" drivingDir="same"/>
    <adjacentRight ref="43497" drivingDir="same"/>
    <laneletType>unknown</laneletType>
    <trafficSignRef ref="43828"/>
  </lanelet>
  <lanelet id="43497">
    <leftBound>
      <point>
        <x>-6.9029</x>
        <y>25.3702</y>
      </point>
      <point>
        <x>-7.1333</x>
        <y>29.1593</y>
      </point>
      <point>
        <x>-7.3479</x>
        <y>32.8121</y>
      </point>
    </leftBound>
    <rightBound>
      <point>
        <x>-4.0745</x>
        <y>25.4374</y>
      </point>
      <point>
        <x>-4.3503</x>
        <y>29.1696</y>
      </point>
      <point>
        <x>-4.6107</x>
        <y>32.7515</y>
      </point>
    </rightBound>
    <predecessor ref="43247"/>
    <successor ref="43523"/>
    <adjacentLeft ref="43495" drivingDir="same"/>
    <laneletType>unknown</laneletType>
    <trafficSignRef ref="43830"/>
  </lanelet>
  <lanelet id="43499">
    <leftBound>
      <point>
        <x>-4.8046</x>
        <y>35.6466</y>
      </point>
      <point>
        <x>-1.0675</x>
        <y>35.619</y>
      </point>
      <point>
        <x>2.6628</x>
        <y>35.628</y>
      </point>
    </leftBound>
    <rightBound>
      <point>
        <x>-4.6107</x>
        <y>32.7515</y>
      </point>
      <point>
        <x>-0.96235</x>
        <y>32.6896</y>
      </point>
      <point>
        <x>2.686</x>
        <y>32.6277</y>
      </point>
    </rightBound>
    <predecessor ref="43513"/>
    <predecessor ref="43527"/>
    <successor ref="43475"/>
    <adjacentLeft ref="43501" drivingDir="opposite"/>
    <laneletType>unknown</laneletType>
    <trafficSignRef ref="43848"/>
  </lanelet>
  <lanelet id="43501">
    <leftBound>
      <point>
        <x>2.6628</x>
        <y>35.628</y>
      </point>
      <point>
        <x>-1.0675</x>
        <y>35.619</y>
      </point>
      <point>
        <x>-4.8046</x>
        <y>35.6466</y>
      </point>
    </leftBound>
    <rightBound>
      <point>
        <x>2.6535</x>
        <y>38.3606</y>
      </point>
      <point>
        <x>-1.166</x>
        <y>38.3479</y>
      </point>
      <point>
        <x>-4.9854</x>
        <y>38.3352</y>
      </point>
    </rightBound>
    <predecessor ref="43477"/>
    <successor ref="43515"/>
    <successor ref="43597"/>
    <adjacentLeft ref="43499" drivingDir="opposite"/>
    <laneletType>unknown</laneletType>
    <trafficSignRef ref="43850"/>
  </lanelet>
  <lanelet id="43503">
    <leftBound>
      <point>
        <x>-24.0708</x>
        <y>35.7104</y>
      </point>
      <point>
        <x>-21.8629</x>
        <y>35.7408</y>
      </point>
      <point>
        <x>-19.6551</x>
        <y>35.7711</y>
      </point>
    </leftBound>
    <rightBound>
      <point>
        <x>-24.0335</x>
        <y>33.0083</y>
      </point>
      <point>
        <x>-21.7679</x>
        <y>33.0446</y>
      </point>
      <point>
        <x>-19.5023</x>
        <y>33.0809</y>
      </point>
    </rightBound>
    <predecessor ref="43471"/>
    <successor ref="43513"/>
    <successor ref="43595"/>
    <adjacentLeft ref="43781" drivingDir="opposite"/>
    <laneletType>unknown</laneletType>
    <trafficSignRef ref="43844"/>
  </lanelet>
  <lanelet id="43505">
    <leftBound>
      <point>
        <x>-17.628</x>
        <y>45.0863</y>
      </point>
      <point>
        <x>-17.406</x>
        <y>41.5462</y>
      </point>
      <point>
        <x>-17.6144</x>
        <y>39.0466</y>
      </point>
      <point>
        <x>-18.0434</x>
        <y>37.5853</y>
      </point>
      <point>
        <x>-19.1045</x>
        <y>36.541</y>
      </point>
      <point>
        <x>-20.6986</x>
        <y>35.7653</y>
      </point>
      <point>
        <x>-24.0708</x>
        <y>35.7104</y>
      </point>
    </leftBound>
    <rightBound>
      <point>
        <x>-20.2052</x>
        <y>45.0129</y>
      </point>
      <point>
        <x>-20.0196</x>
        <y>41.7413</y>
      </point>
      <point>
        <x>-20.1425</x>
        <y>40.2093</y>
      </point>
      <point>
        <x>-20.3646</x>
        <y>39.2238</y>
      </point>
      <point>
        <x>-20.7114</x>
        <y>38.5598</y>
      </point>
      <point>
        <x>-21.4159</x>
        <y>38.2115</y>
      </point>
      <point>
        <x>-24.1063</x>
        <y>38.2186</y>
      </point>
    </rightBound>
    <predecessor ref="43165"/>
    <successor ref="43473"/>
    <laneletType>unknown</laneletType>
    <trafficSignRef ref="43834"/>
  </lanelet>
  <lanelet id="43507">
    <leftBound>
      <point>
        <x>2.6628</x>
        <y>35.628</y>
      </point>
      <point>
        <x>-1.0683</x>
        <y>35.6544</y>
      </point>
      <point>
        <x>-3.6753</x>
        <y>36.4574</y>
      </point>
      <point>
        <x>-5.8734</x>
        <y>37.6728</y>
      </point>
      <point>
        <x>-7.2328</x>
        <y>39.5127</y>
      </point>
      <point>
        <x>-7.7528</x>
        <y>41.9461</y>
      </point>
      <point>
        <x>-7.9716</x>
        <y>45.3614</y>
      </point>
    </leftBound>
    <rightBound>
      <point>
        <x>2.6535</x>
        <y>38.3606</y>
      </point>
      <point>
        <x>-1.0639</x>
        <y>38.3549</y>
      </point>
      <point>
        <x>-2.4858</x>
        <y>38.6587</y>
      </point>
      <point>
        <x>-3.6576</x>
        <y>39.5102</y>
      </point>
      <point>
        <x>-4.647</x>
        <y>40.521</y>
      </point>
      <point>
        <x>-5.1995</x>
        <y>42.0686</y>
      </point>
      <point>
        <x>-5.4409</x>
        <y>45.4335</y>
      </point>
    </rightBound>
    <predecessor ref="43477"/>
    <successor ref="43171"/>
    <laneletType>unknown</laneletType>
    <trafficSignRef ref="43853"/>
  </lanelet>
  <lanelet id="43509">
    <leftBound>
      <point>
        <x>-6.9029</x>
        <y>25.3702</y>
      </point>
      <point>
        <x>-7.0878</x>
        <y>29.5018</y>
      </point>
      <point>
        <x>-6.7482</x>
        <y>32.2808</y>
      </point>
      <point>
        <x>-5.3429</x>
        <y>34.0818</y>
      </point>
      <point>
        <x>-3.3757</x>
        <y>35.1702</y>
      </point>
      <point>
        <x>-1.5939</x>
        <y>35.6045</y>
      </point>
      <point>
        <x>2.6628</x>
        <y>35.628</y>
      </point>
    </leftBound>
    <rightBound>
      <point>
        <x>-4.0745</x>
        <y>25.4374</y>
      </point>
      <point>
        <x>-4.2019</x>
        <y>28.8091</y>
      </point>
      <point>
        <x>-3.6911</x>
        <y>30.0882</y>
      </point>
      <point>
        <x>-2.9272</x>
        <y>31.1881</y>
      </point>
      <point>
        <x>-1.5384</x>
        <y>32.1493</y>
      </point>
      <point>
        <x>0.62424</x>
        <y>32.6198</y>
      </point>
      <point>
        <x>2.686</x>
        <y>32.6277</y>
      </point>
    </rightBound>
    <predecessor ref="43247"/>
    <successor ref="43475"/>
    <laneletType>unknown</laneletType>
    <trafficSignRef ref="43835"/>
  </lanelet>
  <lanelet id="43511">
    <leftBound>
      <point>
        <x>-24.0708</x>
        <y>35.7104</y>
      </point>
      <point>
        <x>-20.7001</x>
        <y>35.7615</y>
      </point>
      <point>
        <x>-19.1929</x>
        <y>35.0815</y>
      </point>
      <point>
        <x>-18.2349</x>
        <y>34.0415</y>
      </point>
      <point>
        <x>-17.3675</x>
        <y>32.2878</y>
      </point>
      <point>
        <x>-16.6014</x>
        <y>29.0161</y>
      </point>
      <point>
        <x>-16.2798</x>
        <y>25.1477</y>
      </point>
    </leftBound>
    <rightBound>
      <point>
        <x>-24.0335</x>
        <y>33.0083</y>
      </point>
      <point>
        <x>-21.5033</x>
        <y>32.9343</y>
      </point>
      <point>
        <x>-20.32</x>
        <y>32.5207</y>
      </point>
      <point>
        <x>-19.8144</x>
        <y>31.5718</y>
      </point>
      <point>
        <x>-19.5654</x>
        <y>30.3226</y>
      </point>
      <point>
        <x>-19.2658</x>
        <y>28.92</y>
      </point>
      <point>
        <x>-19.0426</x>
        <y>25.0821</y>
      </point>
    </rightBound>
    <predecessor ref="43471"/>
    <successor ref="43199"/>
    <successor ref="43451"/>
    <laneletType>unknown</laneletType>
    <trafficSignRef ref="43855"/>
  </lanelet>
  <lanelet id="43513">
    <leftBound>
      <point>
        <x>-19.6551</x>
        <y>35.7711</y>
      </point>
      <point>
        <x>-17.0399</x>
        <y>35.7369</y>
      </point>
      <point>
        <x>-13.9267</x>
        <y>35.7139</y>
      </point>
      <point>
        <x>-10.6152</x>
        <y>35.6895</y>
      </point>
      <point>
        <x>-7.4968</x>
        <y>35.6665</y>
      </point>
      <point>
        <x>-4.8046</x>
        <y>35.6466</y>
      </point>
    </leftBound>
    <rightBound>
      <point>
        <x>-19.5023</x>
        <y>33.0809</y>
      </point>
      <point>
        <x>-16.8577</x>
        <y>33.0224</y>
      </point>
      <point>
        <x>-13.7506</x>
        <y>32.9537</y>
      </point>
      <point>
        <x>-10.4488</x>
        <y>32.8807</y>
      </point>
      <point>
        <x>-7.3479</x>
        <y>32.8121</y>
      </point>
      <point>
        <x>-4.6107</x>
        <y>32.7515</y>
      </point>
    </rightBound>
    <predecessor ref="43503"/>
    <successor ref="43499"/>
    <adjacentLeft ref="43515" drivingDir="opposite"/>
    <laneletType>unknown</laneletType>
    <trafficSignRef ref="43856"/>
  </lanelet>
  <lanelet id="43515">
    <leftBound>
      <point>
        <x>-4.8046</x>
        <y>35.6466</y>
      </point>
      <point>
        <x>-7.4968</x>
        <y>35.6665</y>
      </point>
      <point>
        <x>-10.6152</x>
        <y>35.6895</y>
      </point>
      <point>
        <x>-13.9267</x>
        <y>35.7139</y>
      </point>
      <point>
        <x>-17.0399</x>
        <y>35.7369</y>
      </point>
      <point>
        <x>-19.6551</x>
        <y>35.7711</y>
      </point>
    </leftBound>
    <rightBound>
      <point>
        <x>-4.9854</x>
        <y>38.3352</y>
      </point>
      <point>
        <x>-7.6353</x>
        <y>38.3263</y>
      </point>
      <point>
        <x>-10.7753</x>
        <y>38.3622</y>
      </point>
      <point>
        <x>-14.0817</x>
        <y>38.3667</y>
      </point>
      <point>
        <x>-17.207</x>
        <y>38.2945</y>
      </point>
      <point>
        <x>-19.8121</x>
        <y>38.2858</y>
      </point>
    </rightBound>
    <predecessor ref="43501"/>
    <successor ref="43781"/>
    <adjacentLeft ref="43513" drivingDir="opposite"/>
    <laneletType>unknown</laneletType>
    <trafficSignRef ref="43857"/>
  </lanelet>
  <lanelet id="43517">
    <leftBound>
      <point>
        <x>-14.0817</x>
        <y>38.3667</y>
      </point>
      <point>
        <x>-13.9267</x>
        <y>35.7139</y>
      </point>
      <point>
        <x>-13.7506</x>
        <y>32.9537</y>
      </point>
    </leftBound>
    <rightBound>
      <point>
        <x>-17.207</x>
        <y>38.2945</y>
      </point>
      <point>
        <x>-17.0399</x>
        <y>35.7369</y>
      </point>
      <point>
        <x>-16.8577</x>
        <y>33.0224</y>
      </point>
    </rightBound>
    <predecessor ref="43479"/>
    <successor ref="43489"/>
    <adjacentLeft ref="43783" drivingDir="opposite"/>
    <adjacentRight ref="43519" drivingDir="same"/>
    <laneletType>unknown</laneletType>
    <trafficSignRef ref="43836"/>
  </lanelet>
  <lanelet id="43519">
    <leftBound>
      <point>
        <x>-17.207</x>
        <y>38.2945</y>
      </point>
      <point>
        <x>-17.0399</x>
        <y>35.7369</y>
      </point>
      <point>
        <x>-16.8577</x>
        <y>33.0224</y>
      </point>
    </leftBound>
    <rightBound>
      <point>
        <x>-19.8121</x>
        <y>38.2858</y>
      </point>
      <point>
        <x>-19.6551</x>
        <y>35.7711</y>
      </point>
      <point>
        <x>-19.5023</x>
        <y>33.0809</y>
      </point>
    </rightBound>
    <predecessor ref="43481"/>
    <successor ref="43491"/>
    <adjacentLeft ref="43517" drivingDir="same"/>
    <laneletType>unknown</laneletType>
    <trafficSignRef ref="43837"/>
  </lanelet>
  <lanelet id="43521">
    <leftBound>
      <point>
        <x>-10.4488</x>
        <y>32.8807</y>
      </point>
      <point>
        <x>-10.6152</x>
        <y>35.6895</y>
      </point>
      <point>
        <x>-10.7753</x>
        <y>38.3622</y>
      </point>
    </leftBound>
    <rightBound>
      <point>
        <x>-7.3479</x>
        <y>32.8121</y>
      </point>
      <point>
        <x>-7.4968</x>
        <y>35.6665</y>
      </point>
      <point>
        <x>-7.6353</x>
        <y>38.3263</y>
      </point>
    </rightBound>
    <predecessor ref="43495"/>
    <successor ref="43485"/>
    <adjacentLeft ref="43783" drivingDir="same"/>
    <adjacentRight ref="43523" drivingDir="same"/>
    <laneletType>unknown</laneletType>
    <trafficSignRef ref="43784"/>
  </lanelet>
  <lanelet id="43523">
    <leftBound>
      <point>
        <x>-7.3479</x>
        <y>32.8121</y>
      </point>
      <point>
        <x>-7.4968</x>
        <y>35.6665</y>
      </point>
      <point>
        <x>-7.6353</x>
        <y>38.3263</y>
      </point>
    </leftBound>
    <rightBound>
      <point>
        <x>-4.6107</x>
        <y>32.7515</y>
      </point>
      <point>
        <x>-4.8046</x>
        <y>35.6466</y>
      </point>
      <point>
        <x>-4.9854</x>
        <y>38.3352</y>
      </point>
    </rightBound>
    <predecessor ref="43497"/>
    <successor ref="43487"/>
    <adjacentLeft ref="43521" drivingDir="same"/>
    <laneletType>unknown</laneletType>
    <trafficSignRef ref="43785"/>
  </lanelet>
  <lanelet id="43525">
    <leftBound>
      <point>
        <x>-13.7506</x>
        <y>32.9537</y>
      </point>
      <point>
        <x>-13.9798</x>
        <y>34.4039</y>
      </point>
      <point>
        <x>-14.1936</x>
        <y>34.8445</y>
      </point>
      <point>
        <x>-14.5622</x>
        <y>35.1847</y>
      </point>
      <point>
        <x>-15.1011</x>
        <y>35.5541</y>
      </point>
      <point>
        <x>-15.9153</x>
        <y>35.7317</y>
      </point>
      <point>
        <x>-19.6551</x>
        <y>35.7711</y>
      </point>
    </leftBound>
    <rightBound>
      <point>
        <x>-10.4488</x>
        <y>32.8807</y>
      </point>
      <point>
        <x>-10.9169</x>
        <y>35.1409</y>
      </point>
      <point>
        <x>-11.5982</x>
        <y>36.4424</y>
      </point>
      <point>
        <x>-12.3587</x>
        <y>37.2896</y>
      </point>
      <point>
        <x>-14.0021</x>
        <y>37.8578</y>
      </point>
      <point>
        <x>-16.0367</x>
        <y>38.1329</y>
      </point>
      <point>
        <x>-19.8121</x>
        <y>38.2858</y>
      </point>
    </rightBound>
    <predecessor ref="43493"/>
    <successor ref="43781"/>
    <laneletType>unknown</laneletType>
    <trafficSignRef ref="43786"/>
  </lanelet>
  <lanelet id="43527">
    <leftBound>
      <point>
        <x>-14.0817</x>
        <y>38.3667</y>
      </point>
      <point>
        <x>-13.8638</x>
        <y>36.7655</y>
      </point>
      <point>
        <x>-13.6572</x>
        <y>36.3741</y>
      </point>
      <point>
        <x>-13.2814</x>
        <y>36.0489</y>
      </point>
      <point>
        <x>-12.7702</x>
        <y>35.8972</y>
      </point>
      <point>
        <x>-11.7017</x>
        <y>35.8216</y>
      </point>
      <point>
        <x>-4.8046</x>
        <y>35.6466</y>
      </point>
    </leftBound>
    <rightBound>
      <point>
        <x>-17.207</x>
        <y>38.2945</y>
      </point>
      <point>
        <x>-16.7209</x>
        <y>35.1324</y>
      </point>
      <point>
        <x>-16.1226</x>
        <y>34.4359</y>
      </point>
      <point>
        <x>-15.3746</x>
        <y>33.9597</y>
      </point>
      <point>
        <x>-14.3805</x>
        <y>33.5826</y>
      </point>
      <point>
        <x>-13.4532</x>
        <y>33.3893</y>
      </point>
      <point>
        <x>-4.6107</x>
        <y>32.7515</y>
      </point>
    </rightBound>
    <predecessor ref="43479"/>
    <successor ref="43499"/>
    <laneletType>unknown</laneletType>
    <trafficSignRef ref="43787"/>
  </lanelet>
  <lanelet id="43595">
    <leftBound>
      <point>
        <x>-19.6551</x>
        <y>35.7711</y>
      </point>
      <point>
        <x>-18.0504</x>
        <y>36.0693</y>
      </point>
      <point>
        <x>-16.8592</x>
        <y>36.4491</y>
      </point>
      <point>
        <x>-15.9765</x>
        <y>37.0454</y>
      </point>
      <point>
        <x>-15.3925</x>
        <y>37.7809</y>
      </point>
      <point>
        <x>-14.7232</x>
        <y>39.4388</y>
      </point>
      <point>
        <x>-14.2795</x>
        <y>41.691</y>
      </point>
      <point>
        <x>-14.4606</x>
        <y>45.1765</y>
      </point>
    </leftBound>
    <rightBound>
      <point>
        <x>-19.5023</x>
        <y>33.0809</y>
      </point>
      <point>
        <x>-16.9873</x>
        <y>33.7178</y>
      </point>
      <point>
        <x>-14.8804</x>
        <y>34.9821</y>
      </point>
      <point>
        <x>-13.1983</x>
        <y>36.4522</y>
      </point>
      <point>
        <x>-12.3768</x>
        <y>37.5525</y>
      </point>
      <point>
        <x>-11.5152</x>
        <y>39.5197</y>
      </point>
      <point>
        <x>-10.9574</x>
        <y>41.7646</y>
      </point>
      <point>
        <x>-11.1694</x>
        <y>45.2703</y>
      </point>
    </rightBound>
    <predecessor ref="43503"/>
    <successor ref="43167"/>
    <laneletType>unknown</laneletType>
    <trafficSignRef ref="43849"/>
  </lanelet>
  <lanelet id="43597">
    <leftBound>
      <point>
        <x>-4.8046</x>
        <y>35.6466</y>
      </point>
      <point>
        <x>-8.0683</x>
        <y>35.4274</y>
      </point>
      <point>
        <x>-9.529</x>
        <y>35.1175</y>
      </point>
      <point>
        <x>-10.8337</x>
        <y>34.5207</y>
      </point>
      <point>
        <x>-11.9327</x>
        <y>33.7745</y>
      </point>
      <point>
        <x>-12.7419</x>
        <y>32.6335</y>
      </point>
      <point>
        <x>-13.2898</x>
        <y>30.9889</y>
      </point>
      <point>
        <x>-13.4377</x>
        <y>29.1188</y>
      </point>
      <point>
        <x>-13.1771</x>
        <y>25.2213</y>
      </point>
    </leftBound>
    <rightBound>
      <point>
        <x>-4.9854</x>
        <y>38.3352</y>
      </point>
      <point>
        <x>-8.7483</x>
        <y>38.0423</y>
      </point>
      <point>
        <x>-10.7803</x>
        <y>37.511</y>
      </point>
      <point>
        <x>-13.1613</x>
        <y>36.391</y>
      </point>
      <point>
        <x>-14.8506</x>
        <y>34.9482</y>
      </point>
      <point>
        <x>-15.5793</x>
        <y>33.6073</y>
      </point>
      <point>
        <x>-16.2451</x>
        <y>31.0153</y>
      </point>
      <point>
        <x>-16.5331</x>
        <y>28.9839</y>
      </point>
      <point>
        <x>-16.2798</x>
        <y>25.1477</y>
      </point>
    </rightBound>
    <predecessor ref="43501"/>
    <successor ref="43197"/>
    <laneletType>unknown</laneletType>
    <trafficSignRef ref="43851"/>
  </lanelet>
  <lanelet id="43781">
    <leftBound>
      <point>
        <x>-19.6551</x>
        <y>35.7711</y>
      </point>
      <point>
        <x>-21.8629</x>
        <y>35.7408</y>
      </point>
      <point>
        <x>-24.0708</x>
        <y>35.7104</y>
      </point>
    </leftBound>
    <rightBound>
      <point>
        <x>-19.8121</x>
        <y>38.2858</y>
      </point>
      <point>
        <x>-21.9592</x>
        <y>38.2522</y>
      </point>
      <point>
        <x>-24.1063</x>
        <y>38.2186</y>
      </point>
    </rightBound>
    <predecessor ref="43515"/>
    <predecessor ref="43525"/>
    <successor ref="43473"/>
    <adjacentLeft ref="43503" drivingDir="opposite"/>
    <laneletType>unknown</laneletType>
    <trafficSignRef ref="43840"/>
  </lanelet>
  <lanelet id="43783">
    <leftBound>
      <point>
        <x>-13.7506</x>
        <y>32.9537</y>
      </point>
      <point>
        <x>-13.9267</x>
        <y>35.7139</y>
      </point>
      <point>
        <x>-14.0817</x>
        <y>38.3667</y>
      </point>
    </leftBound>
    <rightBound>
      <point>
        <x>-10.4488</x>
        <y>32.8807</y>
      </point>
      <point>
        <x>-10.6152</x>
        <y>35.6895</y>
      </point>
      <point>
        <x>-10.7753</x>
        <y>38.3622</y>
      </point>
    </rightBound>
    <predecessor ref="43493"/>
    <successor ref="43483"/>
    <adjacentLeft ref="43517" drivingDir="opposite"/>
    <adjacentRight ref="43521" drivingDir="same"/>
    <laneletType>unknown</laneletType>
    <trafficSignRef ref="43788"/>
  </lanelet>
  <trafficSign id="43784">
    <trafficSignElement>
      <trafficSignID>R2-1</trafficSignID>
      <additionalValue>15.6464</additionalValue>
    </trafficSignElement>
    <position>
      <point>
        <x>-7.3479</x>
        <y>32.8121</y>
      </point>
    </position>
    <virtual>false</virtual>
  </trafficSign>
  <trafficSign id="43785">
    <trafficSignElement>
      <trafficSignID>R2-1</trafficSignID>
      <additionalValue>15.6464</additionalValue>
    </trafficSignElement>
    <position>
      <point>
        <x>-4.6107</x>
        <y>32.7515</y>
      </point>
    </position>
    <virtual>false</virtual>
  </trafficSign>
  <trafficSign id="43786">
    <trafficSignElement>
      <trafficSignID>R2-1</trafficSignID>
      <additionalValue>15.6464</additionalValue>
    </trafficSignElement>
    <position>
      <point>
        <x>-10.4488</x>
        <y>32.8807</y>
      </point>
    </position>
    <virtual>false</virtual>
  </trafficSign>
  <trafficSign id="43787">
    <trafficSignElement>
      <trafficSignID>R2-1</trafficSignID>
      <additionalValue>15.6464</additionalValue>
    </trafficSignElement>
    <position>
      <point>
        <x>-17.207</x>
        <y>38.2945</y>
      </point>
    </position>
    <virtual>false</virtual>
  </trafficSign>
  <trafficSign id="43788">
    <trafficSignElement>
      <trafficSignID>R2-1</trafficSignID>
      <additionalValue>15.6464</additionalValue>
    </trafficSignElement>
    <position>
      <point>
        <x>-10.4488</x>
        <y>32.8807</y>
      </point>
    </position>
    <virtual>false</virtual>
  </trafficSign>
  <trafficSign id="43789">
    <trafficSignElement>
      <trafficSignID>R2-1</trafficSignID>
      <additionalValue>15.6464</additionalValue>
    </trafficSignElement>
    <position>
      <point>
        <x>-18.2615</x>
        <y>56.7789</y>
      </point>
    </position>
    <virtual>false</virtual>
  </trafficSign>
  <trafficSign id="43790">
    <trafficSignElement>
      <trafficSignID>R2-1</trafficSignID>
      <additionalValue>15.6464</additionalValue>
    </trafficSignElement>
    <position>
      <point>
        <x>-21.0155</x>
        <y>56.7414</y>
      </point>
    </position>
    <virtual>false</virtual>
  </trafficSign>
  <trafficSign id="43791">
    <trafficSignElement>
      <trafficSignID>R2-1</trafficSignID>
      <additionalValue>15.6464</additionalValue>
    </trafficSignElement>
    <position>
      <point>
        <x>-11.1694</x>
        <y>45.2703</y>
      </point>
    </position>
    <virtual>false</virtual>
  </trafficSign>
  <trafficSign id="43792">
    <trafficSignElement>
      <trafficSignID>R2-1</trafficSignID>
      <additionalValue>15.6464</additionalValue>
    </trafficSignElement>
    <position>
      <point>
        <x>-7.9716</x>
        <y>45.3614</y>
      </point>
    </position>
    <virtual>false</virtual>
  </trafficSign>
  <trafficSign id="43793">
    <trafficSignElement>
      <trafficSignID>R2-1</trafficSignID>
      <additionalValue>15.6464</additionalValue>
    </trafficSignElement>
    <position>
      <point>
        <x>-5.4409</x>
        <y>45.4335</y>
      </point>
    </position>
    <virtual>false</virtual>
  </trafficSign>
  <trafficSign id="43794">
    <trafficSignElement>
      <trafficSignID>R2-1</trafficSignID>
      <additionalValue>15.6464</additionalValue>
    </trafficSignElement>
    <position>
      <point>
        <x>-16.2798</x>
        <y>25.1477</y>
      </point>
    </position>
    <virtual>false</virtual>
  </trafficSign>
  <trafficSign id="43795">
    <trafficSignElement>
      <trafficSignID>R2-1</trafficSignID>
      <additionalValue>15.6464</additionalValue>
    </trafficSignElement>
    <position>
      <point>
        <x>-19.0426</x>
        <y>25.0821</y>
      </point>
    </position>
    <virtual>false</virtual>
  </trafficSign>
  <trafficSign id="43796">
    <trafficSignElement>
      <trafficSignID>R2-1</trafficSignID>
      <additionalValue>15.6464</additionalValue>
    </trafficSignElement>
    <position>
      <point>
        <x>-3.0213</x>
        <y>-14.4261</y>
      </point>
    </position>
    <virtual>false</virtual>
  </trafficSign>
  <trafficSign id="43797">
    <trafficSignElement>
      <trafficSignID>R2-1</trafficSignID>
      <additionalValue>15.6464</additionalValue>
    </trafficSignElement>
    <position>
      <point>
        <x>-15.7122</x>
        <y>4.2664</y>
      </point>
    </position>
    <virtual>false</virtual>
  </trafficSign>
  <trafficSign id="43798">
    <trafficSignElement>
      <trafficSignID>R2-1</trafficSignID>
      <additionalValue>15.6464</additionalValue>
    </trafficSignElement>
    <position>
      <point>
        <x>-18.6596</x>
        <y>4.1916</y>
      </point>
    </position>
    <virtual>false</virtual>
  </trafficSign>
  <trafficSign id="43799">
    <trafficSignElement>
      <trafficSignID>R2-1</trafficSignID>
      <additionalValue>15.6464</additionalValue>
    </trafficSignElement>
    <position>
      <point>
        <x>-15.2468</x>
        <y>-14.3874</y>
      </point>
    </position>
    <virtual>false</virtual>
  </trafficSign>
  <trafficSign id="43800">
    <trafficSignElement>
      <trafficSignID>R2-1</trafficSignID>
      <additionalValue>15.6464</additionalValue>
    </trafficSignElement>
    <position>
      <point>
        <x>0.0</x>
        <y>1.9</y>
      </point>
    </position>
    <virtual>false</virtual>
  </trafficSign>
  <trafficSign id="43801">
    <trafficSignElement>
      <trafficSignID>R2-1</trafficSignID>
      <additionalValue>15.6464</additionalValue>
    </trafficSignElement>
    <position>
      <point>
        <x>-18.2931</x>
        <y>-14.3778</y>
      </point>
    </position>
    <virtual>false</virtual>
  </trafficSign>
  <trafficSign id="43802">
    <trafficSignElement>
      <trafficSignID>R2-1</trafficSignID>
      <additionalValue>15.6464</additionalValue>
    </trafficSignElement>
    <position>
      <point>
        <x>-3.7507</x>
        <y>-51.702</y>
      </point>
    </position>
    <virtual>false</virtual>
  </trafficSign>
  <trafficSign id="43803">
    <trafficSignElement>
      <trafficSignID>R2-1</trafficSignID>
      <additionalValue>15.6464</additionalValue>
    </trafficSignElement>
    <position>
      <point>
        <x>-15.0872</x>
        <y>-24.9786</y>
      </point>
    </position>
    <virtual>false</virtual>
  </trafficSign>
  <trafficSign id="43804">
    <trafficSignElement>
      <trafficSignID>R2-1</trafficSignID>
      <additionalValue>15.6464</additionalValue>
    </trafficSignElement>
    <position>
      <point>
        <x>-15.0872</x>
        <y>-24.9786</y>
      </point>
    </position>
    <virtual>false</virtual>
  </trafficSign>
  <trafficSign id="43805">
    <trafficSignElement>
      <trafficSignID>R2-1</trafficSignID>
      <additionalValue>15.6464</additionalValue>
    </trafficSignElement>
    <position>
      <point>
        <x>-18.0742</x>
        <y>-24.9703</y>
      </point>
    </position>
    <virtual>false</virtual>
  </trafficSign>
  <trafficSign id="43806">
    <trafficSignElement>
      <trafficSignID>R2-1</trafficSignID>
      <additionalValue>15.6464</additionalValue>
    </trafficSignElement>
    <position>
      <point>
        <x>0.7602</x>
        <y>-37.7927</y>
      </point>
    </position>
    <virtual>false</virtual>
  </trafficSign>
  <trafficSign id="43807">
    <trafficSignElement>
      <trafficSignID>R2-1</trafficSignID>
      <additionalValue>15.6464</additionalValue>
    </trafficSignElement>
    <position>
      <point>
        <x>-12.7851</x>
        <y>-51.491</y>
      </point>
    </position>
    <virtual>false</virtual>
  </trafficSign>
  <trafficSign id="43808">
    <trafficSignElement>
      <trafficSignID>R2-1</trafficSignID>
      <additionalValue>15.6464</additionalValue>
    </trafficSignElement>
    <position>
      <point>
        <x>-15.6899</x>
        <y>-51.426</y>
      </point>
    </position>
    <virtual>false</virtual>
  </trafficSign>
  <trafficSign id="43809">
    <trafficSignElement>
      <trafficSignID>R2-1</trafficSignID>
      <additionalValue>15.6464</additionalValue>
    </trafficSignElement>
    <position>
      <point>
        <x>-18.6832</x>
        <y>-51.3561</y>
      </point>
    </position>
    <virtual>false</virtual>
  </trafficSign>
  <trafficSign id="43810">
    <trafficSignElement>
      <trafficSignID>R2-1</trafficSignID>
      <additionalValue>15.6464</additionalValue>
    </trafficSignElement>
    <position>
      <point>
        <x>-7.2239</x>
        <y>-63.3792</y>
      </point>
    </position>
    <virtual>false</virtual>
  </trafficSign>
  <trafficSign id="43811">
    <trafficSignElement>
      <trafficSignID>R2-1</trafficSignID>
      <additionalValue>15.6464</additionalValue>
    </trafficSignElement>
    <position>
      <point>
        <x>-4.3642</x>
        <y>-63.4863</y>
      </point>
    </position>
    <virtual>false</virtual>
  </trafficSign>
  <trafficSign id="43812">
    <trafficSignElement>
      <trafficSignID>R2-1</trafficSignID>
      <additionalValue>15.6464</additionalValue>
    </trafficSignElement>
    <position>
      <point>
        <x>-17.628</x>
        <y>45.0863</y>
      </point>
    </position>
    <virtual>false</virtual>
  </trafficSign>
  <trafficSign id="43813">
    <trafficSignElement>
      <trafficSignID>R2-1</trafficSignID>
      <additionalValue>15.6464</additionalValue>
    </trafficSignElement>
    <position>
      <point>
        <x>-6.6125</x>
        <y>-51.6345</y>
      </point>
    </position>
    <virtual>false</virtual>
  </trafficSign>
  <trafficSign id="43814">
    <trafficSignElement>
      <trafficSignID>R2-1</trafficSignID>
      <additionalValue>15.6464</additionalValue>
    </trafficSignElement>
    <position>
      <point>
        <x>-20.2052</x>
        <y>45.0129</y>
      </point>
    </position>
    <virtual>false</virtual>
  </trafficSign>
  <trafficSign id="43815">
    <trafficSignElement>
      <trafficSignID>R2-1</trafficSignID>
      <additionalValue>15.6464</additionalValue>
    </trafficSignElement>
    <position>
      <point>
        <x>-6.6125</x>
        <y>-51.6345</y>
      </point>
    </position>
    <virtual>false</virtual>
  </trafficSign>
  <trafficSign id="43816">
    <trafficSignElement>
      <trafficSignID>R2-1</trafficSignID>
      <additionalValue>15.6464</additionalValue>
    </trafficSignElement>
    <position>
      <point>
        <x>-10.7753</x>
        <y>38.3622</y>
      </point>
    </position>
    <virtual>false</virtual>
  </trafficSign>
  <trafficSign id="43817">
    <trafficSignElement>
      <trafficSignID>R2-1</trafficSignID>
      <additionalValue>15.6464</additionalValue>
    </trafficSignElement>
    <position>
      <point>
        <x>-3.7507</x>
        <y>-51.702</y>
      </point>
    </position>
    <virtual>false</virtual>
  </trafficSign>
  <trafficSign id="43818">
    <trafficSignElement>
      <trafficSignID>R2-1</trafficSignID>
      <additionalValue>15.6464</additionalValue>
    </trafficSignElement>
    <position>
      <point>
        <x>-7.6353</x>
        <y>38.3263</y>
      </point>
    </position>
    <virtual>false</virtual>
  </trafficSign>
  <trafficSign id="43819">
    <trafficSignElement>
      <trafficSignID>R2-1</trafficSignID>
      <additionalValue>15.6464</additionalValue>
    </trafficSignElement>
    <position>
      <point>
        <x>-8.8449</x>
        <y>-24.9961</y>
      </point>
    </position>
    <virtual>false</virtual>
  </trafficSign>
  <trafficSign id="43820">
    <trafficSignElement>
      <trafficSignID>R2-1</trafficSignID>
      <additionalValue>15.6464</additionalValue>
    </trafficSignElement>
    <position>
      <point>
        <x>-4.9854</x>
        <y>38.3352</y>
      </point>
    </position>
    <virtual>false</virtual>
  </trafficSign>
  <trafficSign id="43821">
    <trafficSignElement>
      <trafficSignID>R2-1</trafficSignID>
      <additionalValue>15.6464</additionalValue>
    </trafficSignElement>
    <position>
      <point>
        <x>-5.9081</x>
        <y>-25.0043</y>
      </point>
    </position>
    <virtual>false</virtual>
  </trafficSign>
  <trafficSign id="43822">
    <trafficSignElement>
      <trafficSignID>R2-1</trafficSignID>
      <additionalValue>15.6464</additionalValue>
    </trafficSignElement>
    <position>
      <point>
        <x>-16.8577</x>
        <y>33.0224</y>
      </point>
    </position>
    <virtual>false</virtual>
  </trafficSign>
  <trafficSign id="43823">
    <trafficSignElement>
      <trafficSignID>R2-1</trafficSignID>
      <additionalValue>15.6464</additionalValue>
    </trafficSignElement>
    <position>
      <point>
        <x>-3.0761</x>
        <y>-25.0123</y>
      </point>
    </position>
    <virtual>false</virtual>
  </trafficSign>
  <trafficSign id="43824">
    <trafficSignElement>
      <trafficSignID>R2-1</trafficSignID>
      <additionalValue>15.6464</additionalValue>
    </trafficSignElement>
    <position>
      <point>
        <x>-19.5023</x>
        <y>33.0809</y>
      </point>
    </position>
    <virtual>false</virtual>
  </trafficSign>
  <trafficSign id="43825">
    <trafficSignElement>
      <trafficSignID>R2-1</trafficSignID>
      <additionalValue>15.6464</additionalValue>
    </trafficSignElement>
    <position>
      <point>
        <x>-8.8655</x>
        <y>-14.4076</y>
      </point>
    </position>
    <virtual>false</virtual>
  </trafficSign>
  <trafficSign id="43826">
    <trafficSignElement>
      <trafficSignID>R2-1</trafficSignID>
      <additionalValue>15.6464</additionalValue>
    </trafficSignElement>
    <position>
      <point>
        <x>-9.8614</x>
        <y>25.3</y>
      </point>
    </position>
    <virtual>false</virtual>
  </trafficSign>
  <trafficSign id="43827">
    <trafficSignElement>
      <trafficSignID>R2-1</trafficSignID>
      <additionalValue>15.6464</additionalValue>
    </trafficSignElement>
    <position>
      <point>
        <x>-5.8442</x>
        <y>-14.4172</y>
      </point>
    </position>
    <virtual>false</virtual>
  </trafficSign>
  <trafficSign id="43828">
    <trafficSignElement>
      <trafficSignID>R2-1</trafficSignID>
      <additionalValue>15.6464</additionalValue>
    </trafficSignElement>
    <position>
      <point>
        <x>-6.9029</x>
        <y>25.3702</y>
      </point>
    </position>
    <virtual>false</virtual>
  </trafficSign>
  <trafficSign id="43829">
    <trafficSignElement>
      <trafficSignID>R2-1</trafficSignID>
      <additionalValue>15.6464</additionalValue>
    </trafficSignElement>
    <position>
      <point>
        <x>-3.0213</x>
        <y>-14.4261</y>
      </point>
    </position>
    <virtual>false</virtual>
  </trafficSign>
  <trafficSign id="43830">
    <trafficSignElement>
      <trafficSignID>R2-1</trafficSignID>
      <additionalValue>15.6464</additionalValue>
    </trafficSignElement>
    <position>
      <point>
        <x>-4.0745</x>
        <y>25.4374</y>
      </point>
    </position>
    <virtual>false</virtual>
  </trafficSign>
  <trafficSign id="43831">
    <trafficSignElement>
      <trafficSignID>R2-1</trafficSignID>
      <additionalValue>15.6464</additionalValue>
    </trafficSignElement>
    <position>
      <point>
        <x>-9.3261</x>
        <y>4.4285</y>
      </point>
    </position>
    <virtual>false</virtual>
  </trafficSign>
  <trafficSign id="43832">
    <trafficSignElement>
      <trafficSignID>R2-1</trafficSignID>
      <additionalValue>15.6464</additionalValue>
    </trafficSignElement>
    <position>
      <point>
        <x>-6.3284</x>
        <y>4.5046</y>
      </point>
    </position>
    <virtual>false</virtual>
  </trafficSign>
  <trafficSign id="43833">
    <trafficSignElement>
      <trafficSignID>R2-1</trafficSignID>
      <additionalValue>15.6464</additionalValue>
    </trafficSignElement>
    <position>
      <point>
        <x>-3.4939</x>
        <y>4.5766</y>
      </point>
    </position>
    <virtual>false</virtual>
  </trafficSign>
  <trafficSign id="43834">
    <trafficSignElement>
      <trafficSignID>R2-1</trafficSignID>
      <additionalValue>15.6464</additionalValue>
    </trafficSignElement>
    <position>
      <point>
        <x>-20.2052</x>
        <y>45.0129</y>
      </point>
    </position>
    <virtual>false</virtual>
  </trafficSign>
  <trafficSign id="43835">
    <trafficSignElement>
      <trafficSignID>R2-1</trafficSignID>
      <additionalValue>15.6464</additionalValue>
    </trafficSignElement>
    <position>
      <point>
        <x>-4.0745</x>
        <y>25.4374</y>
      </point>
    </position>
    <virtual>false</virtual>
  </trafficSign>
  <trafficSign id="43836">
    <trafficSignElement>
      <trafficSignID>R2-1</trafficSignID>
      <additionalValue>15.6464</additionalValue>
    </trafficSignElement>
    <position>
      <point>
        <x>-17.207</x>
        <y>38.2945</y>
      </point>
    </position>
    <virtual>false</virtual>
  </trafficSign>
  <trafficSign id="43837">
    <trafficSignElement>
      <trafficSignID>R2-1</trafficSignID>
      <additionalValue>15.6464</additionalValue>
    </trafficSignElement>
    <position>
      <point>
        <x>-19.8121</x>
        <y>38.2858</y>
      </point>
    </position>
    <virtual>false</virtual>
  </trafficSign>
  <trafficSign id="43838">
    <trafficSignElement>
      <trafficSignID>R2-1</trafficSignID>
      <additionalValue>3.5763</additionalValue>
    </trafficSignElement>
    <position>
      <point>
        <x>0.035172</x>
        <y>-6.8209</y>
      </point>
    </position>
    <virtual>false</virtual>
  </trafficSign>
  <trafficSign id="43839">
    <trafficSignElement>
      <trafficSignID>R2-1</trafficSignID>
      <additionalValue>3.5763</additionalValue>
    </trafficSignElement>
    <position>
      <point>
        <x>12.3666</x>
        <y>1.905</y>
      </point>
    </position>
    <virtual>false</virtual>
  </trafficSign>
  <trafficSign id="43840">
    <trafficSignElement>
      <trafficSignID>R2-1</trafficSignID>
      <additionalValue>3.5763</additionalValue>
    </trafficSignElement>
    <position>
      <point>
        <x>-19.8121</x>
        <y>38.2858</y>
      </point>
    </position>
    <virtual>false</virtual>
  </trafficSign>
  <trafficSign id="43841">
    <trafficSignElement>
      <trafficSignID>R2-1</trafficSignID>
      <additionalValue>3.5763</additionalValue>
    </trafficSignElement>
    <position>
      <point>
        <x>0.41884</x>
        <y>-48.8119</y>
      </point>
    </position>
    <virtual>false</virtual>
  </trafficSign>
  <trafficSign id="43842">
    <trafficSignElement>
      <trafficSignID>R2-1</trafficSignID>
      <additionalValue>3.5763</additionalValue>
    </trafficSignElement>
    <position>
      <point>
        <x>5.738</x>
        <y>-38.0373</y>
      </point>
    </position>
    <virtual>false</virtual>
  </trafficSign>
  <trafficSign id="43843">
    <trafficSignElement>
      <trafficSignID>R2-1</trafficSignID>
      <additionalValue>3.5763</additionalValue>
    </trafficSignElement>
    <position>
      <point>
        <x>-32.4466</x>
        <y>32.9825</y>
      </point>
    </position>
    <virtual>false</virtual>
  </trafficSign>
  <trafficSign id="43844">
    <trafficSignElement>
      <trafficSignID>R2-1</trafficSignID>
      <additionalValue>3.5763</additionalValue>
    </trafficSignElement>
    <position>
      <point>
        <x>-24.0335</x>
        <y>33.0083</y>
      </point>
    </position>
    <virtual>false</virtual>
  </trafficSign>
  <trafficSign id="43845">
    <trafficSignElement>
      <trafficSignID>R2-1</trafficSignID>
      <additionalValue>3.5763</additionalValue>
    </trafficSignElement>
    <position>
      <point>
        <x>-24.1063</x>
        <y>38.2186</y>
      </point>
    </position>
    <virtual>false</virtual>
  </trafficSign>
  <trafficSign id="43846">
    <trafficSignElement>
      <trafficSignID>R2-1</trafficSignID>
      <additionalValue>3.5763</additionalValue>
    </trafficSignElement>
    <position>
      <point>
        <x>-19.0426</x>
        <y>25.0821</y>
      </point>
    </position>
    <virtual>false</virtual>
  </trafficSign>
  <trafficSign id="43847">
    <trafficSignElement>
      <trafficSignID>R2-1</trafficSignID>
      <additionalValue>3.5763</additionalValue>
    </trafficSignElement>
    <position>
      <point>
        <x>-27.2394</x>
        <y>12.4656</y>
      </point>
    </position>
    <virtual>false</virtual>
  </trafficSign>
  <trafficSign id="43848">
    <trafficSignElement>
      <trafficSignID>R2-1</trafficSignID>
      <additionalValue>11.176</additionalValue>
    </trafficSignElement>
    <position>
      <point>
        <x>-4.6107</x>
        <y>32.7515</y>
      </point>
    </position>
    <virtual>false</virtual>
  </trafficSign>
  <trafficSign id="43849">
    <trafficSignElement>
      <trafficSignID>R2-1</trafficSignID>
      <additionalValue>11.176</additionalValue>
    </trafficSignElement>
    <position>
      <point>
        <x>-19.5023</x>
        <y>33.0809</y>
      </point>
    </position>
    <virtual>false</virtual>
  </trafficSign>
  <trafficSign id="43850">
    <trafficSignElement>
      <trafficSignID>R2-1</trafficSignID>
      <additionalValue>11.176</additionalValue>
    </trafficSignElement>
    <position>
      <point>
        <x>2.6535</x>
        <y>38.3606</y>
      </point>
    </position>
    <virtual>false</virtual>
  </trafficSign>
  <trafficSign id="43851">
    <trafficSignElement>
      <trafficSignID>R2-1</trafficSignID>
      <additionalValue>11.176</additionalValue>
    </trafficSignElement>
    <position>
      <point>
        <x>-4.9854</x>
        <y>38.3352</y>
      </point>
    </position>
    <virtual>false</virtual>
  </trafficSign>
  <trafficSign id="43852">
    <trafficSignElement>
      <trafficSignID>R2-1</trafficSignID>
      <additionalValue>11.176</additionalValue>
    </trafficSignElement>
    <position>
      <point>
        <x>2.686</x>
        <y>32.6277</y>
      </point>
    </position>
    <virtual>false</virtual>
  </trafficSign>
  <trafficSign id="43853">
    <trafficSignElement>
      <trafficSignID>R2-1</trafficSignID>
      <additionalValue>11.176</additionalValue>
    </trafficSignElement>
    <position>
      <point>
        <x>2.6535</x>
        <y>38.3606</y>
      </point>
    </position>
    <virtual>false</virtual>
  </trafficSign>
  <trafficSign id="43854">
    <trafficSignElement>
      <trafficSignID>R2-1</trafficSignID>
      <additionalValue>11.176</additionalValue>
    </trafficSignElement>
    <position>
      <point>
        <x>35.365</x>
        <y>38.3787</y>
      </point>
    </position>
    <virtual>false</virtual>
  </trafficSign>
  <trafficSign id="43855">
    <trafficSignElement>
      <trafficSignID>R2-1</trafficSignID>
      <additionalValue>11.176</additionalValue>
    </trafficSignElement>
    <position>
      <point>
        <x>-24.0335</x>
        <y>33.0083</y>
      </point>
    </position>
    <virtual>false</virtual>
  </trafficSign>
  <trafficSign id="43856">
    <trafficSignElement>
      <trafficSignID>R2-1</trafficSignID>
      <additionalValue>11.176</additionalValue>
    </trafficSignElement>
    <position>
      <point>
        <x>-19.5023</x>
        <y>33.0809</y>
      </point>
    </position>
    <virtual>false</virtual>
  </trafficSign>
  <trafficSign id="43857">
    <trafficSignElement>
      <trafficSignID>R2-1</trafficSignID>
      <additionalValue>11.176</additionalValue>
    </trafficSignElement>
    <position>
      <point>
        <x>-4.9854</x>
        <y>38.3352</y>
      </point>
    </position>
    <virtual>false</virtual>
  </trafficSign>
  <dynamicObstacle id="413">
    <type>car</type>
    <shape>
      <rectangle>
        <length>4.6634</length>
        <width>2.0117</width>
      </rectangle>
    </shape>
    <initialState>
      <position>
        <point>
          <x>-16.2799</x>
          <y>-48.8364</y>
        </point>
      </position>
      <orientation>
        <exact>-1.7126</exact>
      </orientation>
      <time>
        <exact>0</exact>
      </time>
      <velocity>
        <exact>2.6457</exact>
      </velocity>
      <acceleration>
        <exact>0.0</exact>
      </acceleration>
    </initialState>
    <trajectory>
      <state>
        <position>
          <point>
            <x>-16.3173</x>
            <y>-49.0982</y>
          </point>
        </position>
        <orientation>
          <exact>-1.7134</exact>
        </orientation>
        <time>
          <exact>1</exact>
        </time>
        <velocity>
          <exact>2.6457</exact>
        </velocity>
        <acceleration>
          <exact>0.0</exact>
        </acceleration>
      </state>
    </trajectory>
  </dynamicObstacle>
  <dynamicObstacle id="415">
    <type>car</type>
    <shape>
      <rectangle>
        <length>4.7549</length>
        <width>1.8288</width>
      </rectangle>
    </shape>
    <initialState>
      <position>
        <point>
          <x>-16.4411</x>
          <y>-36.0497</y>
        </point>
      </position>
      <orientation>
        <exact>-1.5504</exact>
      </orientation>
      <time>
        <exact>0</exact>
      </time>
      <velocity>
        <exact>4.761</exact>
      </velocity>
      <acceleration>
        <exact>3.4107</exact>
      </acceleration>
    </initialState>
    <trajectory>
      <state>
        <position>
          <point>
            <x>-16.4381</x>
            <y>-36.4825</y>
          </point>
        </position>
        <orientation>
          <exact>-1.563</exact>
        </orientation>
        <time>
          <exact>1</exact>
        </time>
        <velocity>
          <exact>4.9743</exact>
        </velocity>
        <acceleration>
          <exact>1.8898</exact>
        </acceleration>
      </state>
    </trajectory>
  </dynamicObstacle>
  <dynamicObstacle id="418">
    <type>car</type>
    <shape>
      <rectangle>
        <length>4.4501</length>
        <width>1.8288</width>
      </rectangle>
    </shape>
    <initialState>
      <position>
        <point>
          <x>-12.9279</x>
          <y>-44.8317</y>
        </point>
      </position>
      <orientation>
        <exact>-1.6684</exact>
      </orientation>
      <time>
        <exact>0</exact>
      </time>
      <velocity>
        <exact>2.411</exact>
      </velocity>
      <acceleration>
        <exact>-3.4564</exact>
      </acceleration>
    </initialState>
    <trajectory>
      <state>
        <position>
          <point>
            <x>-12.936</x>
            <y>-45.0253</y>
          </point>
        </position>
        <orientation>
          <exact>-1.635</exact>
        </orientation>
        <time>
          <exact>1</exact>
        </time>
        <velocity>
          <exact>1.8715</exact>
        </velocity>
        <acceleration>
          <exact>-3.4199</exact>
        </acceleration>
      </state>
    </trajectory>
  </dynamicObstacle>
  <dynamicObstacle id="419">
    <type>car</type>
    <shape>
      <rectangle>
        <length>4.9073</length>
        <width>1.9812</width>
      </rectangle>
    </shape>
    <initialState>
      <position>
        <point>
          <x>-12.1225</x>
          <y>-34.7351</y>
        </point>
      </position>
      <orientation>
        <exact>-1.5381</exact>
      </orientation>
      <time>
        <exact>0</exact>
      </time>
      <velocity>
        <exact>5.5199</exact>
      </velocity>
      <acceleration>
        <exact>0.0</exact>
      </acceleration>
    </initialState>
    <trajectory>
      <state>
        <position>
          <point>
            <x>-12.1076</x>
            <y>-35.2875</y>
          </point>
        </position>
        <orientation>
          <exact>-1.5438</exact>
        </orientation>
        <time>
          <exact>1</exact>
        </time>
        <velocity>
          <exact>5.5626</exact>
        </velocity>
        <acceleration>
          <exact>0.63398</exact>
        </acceleration>
      </state>
    </trajectory>
  </dynamicObstacle>
  <dynamicObstacle id="420">
    <type>car</type>
    <shape>
      <rectangle>
        <length>4.4501</length>
        <width>1.9812</width>
      </rectangle>
    </shape>
    <initialState>
      <position>
        <point>
          <x>-13.5123</x>
          <y>-9.3388</y>
        </point>
      </position>
      <orientation>
        <exact>-1.5193</exact>
      </orientation>
      <time>
        <exact>0</exact>
      </time>
      <velocity>
        <exact>6.9159</exact>
      </velocity>
      <acceleration>
        <exact>0.0</exact>
      </acceleration>
    </initialState>
    <trajectory>
      <state>
        <position>
          <point>
            <x>-13.4768</x>
            <y>-10.0297</y>
          </point>
        </position>
        <orientation>
          <exact>-1.519</exact>
        </orientation>
        <time>
          <exact>1</exact>
        </time>
        <velocity>
          <exact>6.9159</exact>
        </velocity>
        <acceleration>
          <exact>-0.009144</exact>
        </acceleration>
      </state>
    </trajectory>
  </dynamicObstacle>
  <dynamicObstacle id="423">
    <type>car</type>
    <shape>
      <rectangle>
        <length>5.1816</length>
        <width>1.9812</width>
      </rectangle>
    </shape>
    <initialState>
      <position>
        <point>
          <x>-16.4916</x>
          <y>33.5257</y>
        </point>
      </position>
      <orientation>
        <exact>-1.532</exact>
      </orientation>
      <time>
        <exact>0</exact>
      </time>
      <velocity>
        <exact>12.1737</exact>
      </velocity>
      <acceleration>
        <exact>-1.4722</exact>
      </acceleration>
    </initialState>
    <trajectory>
      <state>
        <position>
          <point>
            <x>-16.3904</x>
            <y>32.3107</y>
          </point>
        </position>
        <orientation>
          <exact>-1.5119</exact>
        </orientation>
        <time>
          <exact>1</exact>
        </time>
        <velocity>
          <exact>12.1432</exact>
        </velocity>
        <acceleration>
          <exact>-1.5606</exact>
        </acceleration>
      </state>
    </trajectory>
  </dynamicObstacle>
  <dynamicObstacle id="443">
    <type>car</type>
    <shape>
      <rectangle>
        <length>4.7244</length>
        <width>2.1336</width>
      </rectangle>
    </shape>
    <initialState>
      <position>
        <point>
          <x>-12.8044</x>
          <y>23.9332</y>
        </point>
      </position>
      <orientation>
        <exact>-1.6094</exact>
      </orientation>
      <time>
        <exact>0</exact>
      </time>
      <velocity>
        <exact>9.9822</exact>
      </velocity>
      <acceleration>
        <exact>3.7399</exact>
      </acceleration>
    </initialState>
    <trajectory>
      <state>
        <position>
          <point>
            <x>-12.8122</x>
            <y>22.9403</y>
          </point>
        </position>
        <orientation>
          <exact>-1.615</exact>
        </orientation>
        <time>
          <exact>1</exact>
        </time>
        <velocity>
          <exact>10.5461</exact>
        </velocity>
        <acceleration>
          <exact>3.7399</exact>
        </acceleration>
      </state>
    </trajectory>
  </dynamicObstacle>
  <dynamicObstacle id="449">
    <type>car</type>
    <shape>
      <rectangle>
        <length>4.572</length>
        <width>1.9812</width>
      </rectangle>
    </shape>
    <initialState>
      <position>
        <point>
          <x>-15.8574</x>
          <y>55.4078</y>
        </point>
      </position>
      <orientation>
        <exact>-1.4977</exact>
      </orientation>
      <time>
        <exact>0</exact>
      </time>
      <velocity>
        <exact>10.8753</exact>
      </velocity>
      <acceleration>
        <exact>-0.48768</exact>
      </acceleration>
    </initialState>
    <trajectory>
      <state>
        <position>
          <point>
            <x>-15.822</x>
            <y>54.32</y>
          </point>
        </position>
        <orientation>
          <exact>-1.5144</exact>
        </orientation>
        <time>
          <exact>1</exact>
        </time>
        <velocity>
          <exact>10.8722</exact>
        </velocity>
        <acceleration>
          <exact>-1.524</exact>
        </acceleration>
      </state>
    </trajectory>
  </dynamicObstacle>
  <planningProblem id="1500">
    <initialState>
      <position>
        <point>
          <x>-21.759</x>
          <y>13.6344</y>
        </point>
      </position>
      <orientation>
        <exact>0.0</exact>
      </orientation>
      <time>
        <exact>0</exact>
      </time>
      <velocity>
        <exact>0.0</exact>
      </velocity>
      <yawRate>
        <exact>0.0</exact>
      </yawRate>
      <slipAngle>
        <exact>0.0</exact>
      </slipAngle>
    </initialState>
    <goalState>
      <position>
        <lanelet ref="43201"/>
        <lanelet ref="43205"/>
      </position>
      <time>
        <intervalStart>50</intervalStart>
        <intervalEnd>50</intervalEnd>
      </time>
    </goalState>
  </planningProblem>
</commonRoad>
